"""Reproducing the paper's figures: run shipped specs, write MCAP, .rrd, PNG and PDF."""
from __future__ import annotations

import pathlib
import time

from ..errors import NonschwError, did_you_mean
from ..files import check_output, is_our_figure, is_our_recording
from ..scan import load_spec, read_dataset, shipped_specs_dir
from .plots import export_figures
from .recording import build_recording


def check_product_paths(out_dir, stem: str, *, plots: bool = True, rrd: bool = True, inputs=()) -> None:
    """Refuse (one line) product paths ``out_dir/STEM.rrd|.png|.pdf`` that may not be written:
    links, FIFOs and devices, journals, foreign files (``files.check_output``). A scan calls this
    before it runs, so that a refused product costs no computation."""
    out_dir = pathlib.Path(out_dir)
    hint = "move it away or choose another --out (a run replaces only products of its own, --overwrite or not)"
    if rrd:
        check_output(out_dir / f"{stem}.rrd", inputs=inputs, ours=is_our_recording, what="recording", hint=hint)
    for suffix in (".png", ".pdf") if plots else ():
        check_output(out_dir / f"{stem}{suffix}", inputs=inputs, ours=is_our_figure, what="figure", hint=hint)


def check_products(mcap_path, *, plots: bool = True, rrd: bool = True, out_dir=None, ds=None):
    """Refuse (one line) before anything is written: products replace only products of ours,
    never the journal, never a foreign file. Returns (dataset, out_dir)."""
    ds = read_dataset(mcap_path, tolerate_truncation=False) if ds is None else ds
    out_dir = pathlib.Path(out_dir) if out_dir is not None else pathlib.Path(mcap_path).parent
    check_product_paths(out_dir, pathlib.Path(mcap_path).stem, plots=plots, rrd=rrd, inputs=[mcap_path])
    return ds, out_dir


def write_products(mcap_path, *, plots: bool = True, rrd: bool = True, out_dir=None, checked: bool = False) -> dict:
    """The products of a stored run: the .rrd (unless ``rrd`` is False) and the PNG/PDF figure
    (unless ``plots`` is False), written to ``out_dir`` (default: beside the MCAP), every output
    checked first (``check_products``; ``checked``: the caller has just done so)."""
    if checked:
        ds = read_dataset(mcap_path, tolerate_truncation=False)
        out_dir = pathlib.Path(out_dir) if out_dir is not None else pathlib.Path(mcap_path).parent
    else:
        ds, out_dir = check_products(mcap_path, plots=plots, rrd=rrd, out_dir=out_dir)
    out: dict = {}
    if rrd:
        out["rrd"] = str(build_recording(ds, out_dir / f"{pathlib.Path(mcap_path).stem}.rrd"))
    if plots:
        out["figures"] = [str(p) for p in export_figures(ds, out_dir)]
    return out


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
              threads: int | None = None, plots: bool = True, show_progress: bool = True, log=None) -> list[dict]:
    """Run each chosen spec (continuing an existing journal of the same spec) and write its
    products; returns one row per figure: name, orbits, wall_s, transitions, files."""
    from ..scan import run_scan  # (Taichi: not imported where only products are written)

    rows = []
    for path in figure_specs(which):
        spec = load_spec(path, preset)
        t0 = time.perf_counter()
        outcome = run_scan(spec, out_dir, resume=True, arch=arch, threads=threads, show_progress=show_progress,
                           log=log)
        if outcome.interrupted:
            raise KeyboardInterrupt
        files = write_products(outcome.mcap, plots=plots)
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
