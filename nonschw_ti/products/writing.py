"""The products of a stored run: its rerun recording (.rrd) and its PNG/PDF figure, every output
path checked (``files.check_output``) before anything is written."""
from __future__ import annotations

import pathlib

from ..files import check_output, is_our_figure, is_our_recording
from ..scan import read_dataset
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


def write_products(mcap_path, *, plots: bool = True, rrd: bool = True, out_dir=None, checked: bool = False,
                   style: str = "screen") -> dict:
    """The products of a stored run: the .rrd (unless ``rrd`` is False) and the PNG/PDF figure
    (unless ``plots`` is False; in ``style``, ``plots.STYLES``), written to ``out_dir`` (default:
    beside the MCAP), every output checked first (``check_products``; ``checked``: the caller has
    just done so)."""
    if checked:
        ds = read_dataset(mcap_path, tolerate_truncation=False)
        out_dir = pathlib.Path(out_dir) if out_dir is not None else pathlib.Path(mcap_path).parent
    else:
        ds, out_dir = check_products(mcap_path, plots=plots, rrd=rrd, out_dir=out_dir)
    out: dict = {}
    if rrd:
        out["rrd"] = str(build_recording(ds, out_dir / f"{pathlib.Path(mcap_path).stem}.rrd"))
    if plots:
        out["figures"] = [str(p) for p in export_figures(ds, out_dir, style=style)]
    return out
