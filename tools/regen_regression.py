"""Regenerate the archived regression datasets in tests/data (deliberately; tests never do).

    python -m tools.regen_regression [--yes]

Each dataset is a shipped spec run with a given preset; tests/data/README.md records how they
were made. Without --yes it only says what it would rewrite.
"""
from __future__ import annotations

import argparse
import pathlib
import shutil
import sys
import tempfile

from nonschw_ti.scan import find_spec, load_spec, run_scan

#: (shipped spec, preset) of each archived dataset, written to tests/data/<spec>.mcap
ARCHIVE = (("fig06a", "quick"), ("fig01c", "quick"), ("map_Q_k0", "tiny"))
DATA = pathlib.Path(__file__).resolve().parent.parent / "tests" / "data"


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m tools.regen_regression", description=__doc__.splitlines()[0])
    parser.add_argument("--yes", action="store_true", help="really overwrite tests/data/*.mcap")
    args = parser.parse_args(argv)
    if not args.yes:
        for spec, preset in ARCHIVE:
            print(f"would rewrite {DATA / (spec + '.mcap')} from scans/{spec}.toml --preset {preset}")
        print("pass --yes to do it")
        return 0
    DATA.mkdir(parents=True, exist_ok=True)
    for spec_name, preset in ARCHIVE:
        spec = load_spec(find_spec(spec_name), preset)
        with tempfile.TemporaryDirectory() as tmp:
            out = run_scan(spec, tmp, show_progress=False)
            shutil.copy(out.mcap, DATA / f"{spec_name}.mcap")
        print(f"{DATA / (spec_name + '.mcap')}: {out.orbits} orbits, {out.wall_s:.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
