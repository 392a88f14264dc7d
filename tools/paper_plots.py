"""Export the paper-style figures of every stored run in a folder, without re-running.

    python -m tools.paper_plots RUN_DIR [--out DIR] [--rrd]

For each RUN_DIR/*.mcap: NAME.png and NAME.pdf (threshold plot, FLI map, multi-panel
sections or Delta J / tau / FLI curves, chosen by the run's kind), and with --rrd the rerun
recording NAME.rrd. The products are those of ``nonschw_ti.products.write_products``.
"""
from __future__ import annotations

import argparse
import pathlib
import sys

from nonschw_ti.products import write_products
from nonschw_ti.scan import JournalError


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m tools.paper_plots", description=__doc__.splitlines()[0])
    parser.add_argument("run_dir", help="a folder of runs (*.mcap)")
    parser.add_argument("--out", default=None, help="where to write the figures (default: RUN_DIR)")
    parser.add_argument("--rrd", action="store_true", help="also write the rerun recordings")
    args = parser.parse_args(argv)

    run_dir = pathlib.Path(args.run_dir)
    runs = sorted(run_dir.glob("*.mcap")) if run_dir.is_dir() else []
    if not runs:
        print(f"paper_plots: error: {run_dir} holds no .mcap runs", file=sys.stderr)
        return 2
    out = pathlib.Path(args.out) if args.out else run_dir
    out.mkdir(parents=True, exist_ok=True)
    status = 0
    for path in runs:
        try:
            files = write_products(path, plots=True, rrd=args.rrd, out_dir=out)
        except JournalError as exc:
            print(f"paper_plots: skipped {exc}", file=sys.stderr)
            status = 1
            continue
        print(f"{path.stem}: {', '.join(files.get('figures', []) + ([files['rrd']] if 'rrd' in files else []))}")
    return status


if __name__ == "__main__":
    sys.exit(main())
