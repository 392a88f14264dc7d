"""Reproducing the paper's figures: run shipped specs, write MCAP, .rrd, PNG and PDF (the products
of each run written by ``products.writing.write_products``)."""
from __future__ import annotations

import pathlib
import time

from ..errors import NonschwError, did_you_mean
from ..products.writing import write_products
from ..scan import load_spec, shipped_specs_dir


def figure_specs(which: str) -> list[pathlib.Path]:
    """Shipped specs for ``which``: 'all' (every figure spec), a name ('fig06a') or a prefix ('fig06')."""
    specs = sorted(shipped_specs_dir().glob("*.toml"))
    if which == "all":
        return [p for p in specs if p.stem.startswith("fig")]
    chosen = [p for p in specs if p.stem == which] or [p for p in specs if p.stem.startswith(which)]
    if not chosen:
        hint = did_you_mean(which, [p.stem for p in specs])
        raise NonschwError(f"no shipped spec matches {which!r}{hint}; try 'all' or one of fig01a .. fig14b")
    return chosen


def reproduce(which: str, *, preset: str | None = "quick", out_dir="figures", arch: str = "cpu",
              threads: int | None = None, plots: bool = True, show_progress: bool = True, log=None,
              style: str = "screen") -> list[dict]:
    """Run each chosen spec (continuing an existing journal of the same spec) and write its
    products (figures in ``style``, ``products.plots.STYLES``); returns one row per figure: name,
    orbits, wall_s, transitions, files."""
    from ..scan import run_scan  # (Taichi: not imported where only products are written)

    rows = []
    for path in figure_specs(which):
        spec = load_spec(path, preset)
        t0 = time.perf_counter()
        outcome = run_scan(spec, out_dir, resume=True, arch=arch, threads=threads, show_progress=show_progress,
                           log=log)
        if outcome.interrupted:
            raise KeyboardInterrupt
        files = write_products(outcome.mcap, plots=plots, style=style)
        rows.append({"figure": spec.name, "orbits": outcome.orbits, "wall_s": time.perf_counter() - t0,
                     "tiles_run": outcome.tiles_run,
                     "transitions": outcome.transitions, "status_counts": outcome.status_counts,
                     "mcap": str(outcome.mcap), **files})
    return rows


def format_table(rows: list[dict]) -> str:
    lines = [f"{'figure':10} {'orbits':>7} {'wall s':>8}  transitions / status"]
    for r in rows:
        trans = "; ".join(f"{t['axis']} {t['between'][0]:.4g}..{t['between'][1]:.4g} -> {t['to']}"
                          for t in r["transitions"]) or ", ".join(f"{k} {v}" for k, v in r["status_counts"].items())
        lines.append(f"{r['figure']:10} {r['orbits']:7d} {r['wall_s']:8.1f}  {trans}")
    lines.append(f"{'total':10} {sum(r['orbits'] for r in rows):7d} {sum(r['wall_s'] for r in rows):8.1f}")
    return "\n".join(lines)
