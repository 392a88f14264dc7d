"""Figures from results (matplotlib, Agg backend; PNG or PDF by the file's suffix)."""
from __future__ import annotations

import pathlib

import numpy as np

from .errors import NonschwError


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def save_figure(fig, path) -> pathlib.Path:
    """Write ``fig`` to ``path`` (.png or .pdf) and close it."""
    path = pathlib.Path(path)
    if path.suffix.lower() not in (".png", ".pdf"):
        raise NonschwError(f"plot file {str(path)!r} must end in .png or .pdf")
    if not path.parent.exists():
        raise NonschwError(f"plot folder {str(path.parent)!r} does not exist")
    fig.savefig(path, dpi=150)
    _pyplot().close(fig)
    return path


def section_figure(result, labels=None, ax=None):
    """Poincare section: r against p_r, small dots, one colour per orbit, legend with r0."""
    plt = _pyplot()
    fig = None
    if ax is None:
        fig, ax = plt.subplots(figsize=(5.5, 4.5), constrained_layout=True)
    pts = result.section
    for i in range(result.n):
        d = pts.points(i)
        label = labels[i] if labels is not None else f"r0 = {result.initial[i, 0]:g}"
        ax.plot(d["r"], d["p_r"], ".", ms=1.5, label=f"{label} ({d['r'].size})")
    ax.set_xlabel("r  [M]")
    ax.set_ylabel("p_r")
    ax.set_title("Poincare section  theta = pi/2, p_theta > 0" if result.section is not None else "")
    ax.legend(markerscale=6, fontsize="small", loc="best")
    return fig if fig is not None else ax.figure


def fli_curve_figure(result, threshold: float = 6.0, ax=None):
    """FLI against log10 w for every orbit of a run with samples, with the threshold dashed."""
    plt = _pyplot()
    fig = None
    if ax is None:
        fig, ax = plt.subplots(figsize=(5.5, 4.0), constrained_layout=True)
    h = result.history
    for i in range(result.n):
        m = int(result.history_count[i])
        w, f = h["w"][i, 1:m], h["fli"][i, 1:m]
        keep = w > 0
        ax.plot(np.log10(w[keep]), f[keep], lw=1.0, label=f"r0 = {result.initial[i, 0]:g}")
    ax.axhline(threshold, ls="--", color="k", lw=0.8, label=f"threshold {threshold:g}")
    ax.set_xlabel("log10 w")
    ax.set_ylabel("FLI")
    ax.legend(fontsize="small")
    return fig if fig is not None else ax.figure
