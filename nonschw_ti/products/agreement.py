"""Where two readings of one grid agree: two maps (any two indicators: the two-particle FLI and the
REM, the tangent FLI and SALI, ...), each read by its own reading against its own threshold.

``agreement(a, b)`` counts, on the cells both maps computed and both classify, the cells whose
classes agree, with the Wilson interval of the share and the 2 x 2 table of classes, and lists
the others with both readings; ``agreement_figure`` draws it (a 2-D map: one colour per pair of
classes; a 1-D scan: both readings' scores on their thresholds' scale, the disagreeing points
marked). ``nonschw-ti agree A.mcap B.mcap`` prints it and draws it with ``--plot``.
"""
from __future__ import annotations

import numpy as np

from ..errors import NonschwError
from ..scan.dataset import Dataset, wilson_interval
from .compare import check_same_grid

#: The classes a cell can hold in each map.
CLASSES = ("regular", "chaotic")
#: Colours of the agreement map: both regular, both chaotic, A chaotic only, B chaotic only.
COLOURS = {("regular", "regular"): "#4575b4", ("chaotic", "chaotic"): "#d73027",
           ("chaotic", "regular"): "#fdae61", ("regular", "chaotic"): "#9e5fb0"}


def _described(d: Dataset) -> str:
    reads = d.reads
    side = "at or below" if reads.chaotic == "below" else "at or above"
    return f"{d.method} ({reads.name} {side} {d.threshold:g} reads chaotic)"


def agreement(a: Dataset, b: Dataset) -> dict:
    """The class agreement of two maps of one grid (module doc): {"fraction", "low", "high",
    "agree", "of", "table": {"A/B": count}, "disagree": [rows], "a", "b" (what each reads)}."""
    for d in (a, b):
        if d.kind != "fli" or d.reads is None:
            raise NonschwError(f"{d.path}: agree reads maps by their readings; this is a {d.kind} scan"
                               + ("" if d.kind != "fli" else f" of {d.method}, which has no reading"))
    check_same_grid(a, b)
    ca, cb = a.classification(), b.classification()
    both = a.computed & b.computed & np.isin(ca, CLASSES) & np.isin(cb, CLASSES)
    differ = both & (ca != cb)
    n, k = int(both.sum()), int(both.sum() - differ.sum())
    low, high = wilson_interval(k, n) if n else (None, None)  # (None, not NaN: JSON holds it)
    names = [ax["name"] for ax in a.axes]
    where = {name: a.arrays[name if name in a.arrays else a.system.start_names[0]] for name in names}
    rows = [{"orbit": int(o), **{name: float(where[name][o]) for name in names}, "a": str(ca[o]),
             "b": str(cb[o]), f"{a.reads.name}_a": float(a.arrays[a.reads.name][o]),
             f"{b.reads.name}_b": float(b.arrays[b.reads.name][o])} for o in np.flatnonzero(differ)]
    table = {f"{x}/{y}": int(np.sum(both & (ca == x) & (cb == y))) for x in CLASSES for y in CLASSES}
    return {"fraction": k / n if n else None, "low": low, "high": high, "agree": k, "of": n,
            "table": table, "disagree": rows, "a": _described(a), "b": _described(b),
            "not_compared": int(a.n_orbits - n)}


def format_agreement(a: Dataset, b: Dataset, r: dict) -> str:
    lines = [f"A: {a.path}  {r['a']}", f"B: {b.path}  {r['b']}"]
    if r["of"]:
        lines.append(f"same class on {r['agree']} of {r['of']} cells: {100 * r['fraction']:.2f} % "
                     f"(95 % interval {100 * r['low']:.2f}-{100 * r['high']:.2f} %)")
    else:
        lines.append("no cell is classified by both")
    lines.append("classes (A/B): " + ", ".join(f"{key} {count}" for key, count in r["table"].items()))
    if r["not_compared"]:
        lines.append(f"not compared: {r['not_compared']} cells (not computed or not classified in one of them)")
    if r["disagree"]:
        keys = [k for k in r["disagree"][0] if k.endswith(("_a", "_b"))]
        lines.append(f"{len(r['disagree'])} cells disagree:")
        for row in r["disagree"][:50]:
            where = ", ".join(f"{k} = {row[k]:.6g}" for k in row if k not in ("orbit", "a", "b", *keys))
            lines.append(f"  cell {row['orbit']:6d} ({where}): A {row['a']} ({keys[0][:-2]} {row[keys[0]]:.4g}), "
                         f"B {row['b']} ({keys[1][:-2]} {row[keys[1]]:.4g})")
        if len(r["disagree"]) > 50:
            lines.append(f"  ... and {len(r['disagree']) - 50} more (--json lists them all)")
    return "\n".join(lines)


def agreement_figure(a: Dataset, b: Dataset, r: dict):
    """The agreement drawn: a 2-D map of the pairs of classes, or for a 1-D scan both readings'
    scores over the axis (each on its own threshold, ``Output.oriented``), disagreeing points ringed."""
    from matplotlib.patches import Patch

    from .plots import _pyplot, _scientific, _size, axis_label

    plt = _pyplot()
    ca, cb = a.classification(), b.classification()
    title = (f"A {a.name} ({a.method}) against B {b.name} ({b.method})\nsame class on "
             + (f"{100 * r['fraction']:.1f} % of the {r['of']} cells both computed" if r["of"] else "no cell"))
    if len(a.axes) == 2:
        fig, ax = plt.subplots(figsize=_size(6.0, 4.8), constrained_layout=True)
        (a0, a1) = a.axes
        x, y = np.asarray(a0["values"]), np.asarray(a1["values"])
        rgb = np.full((a.n_orbits, 3), 0.8)
        computed = a.computed & b.computed
        for (p, q), colour in COLOURS.items():
            pick = a.present & b.present & (ca == p) & (cb == q)
            shade = np.array([int(colour[i:i + 2], 16) / 255 for i in (1, 3, 5)])
            rgb[pick & computed] = shade
            rgb[pick & ~computed] = 0.45 * shade + 0.55  # (a refined map's filled cells: as they show, lighter)
        ax.imshow(rgb.reshape(*a.grid_shape, 3).transpose(1, 0, 2), origin="lower", aspect="auto",
                  extent=(x[0], x[-1], y[0], y[-1]), interpolation="nearest")
        handles = [Patch(facecolor=c, label=f"A {p}, B {q} ({r['table'][f'{p}/{q}']})") for (p, q), c in COLOURS.items()]
        if (a.present & b.present & ~computed).any():
            handles.append(Patch(facecolor="0.85", label="lighter: filled cells (not counted)"))
        grey = ~(a.present & b.present & np.isin(ca, CLASSES) & np.isin(cb, CLASSES))
        if grey.any():
            handles.append(Patch(facecolor="0.8", label=f"no class in one of them ({int(grey.sum())})"))
        ax.legend(handles=handles, fontsize="x-small", loc="upper right", framealpha=0.85)
        ax.set_xlabel(axis_label(a, a0["name"]))
        ax.set_ylabel(axis_label(a, a1["name"]))
        _scientific(ax, "x", "y")
    elif len(a.axes) == 1:
        fig, ax = plt.subplots(figsize=_size(6.0, 4.2), constrained_layout=True)
        x = np.asarray(a.axes[0]["values"])
        for d, style, name in ((a, "o-", "A"), (b, "s--", "B")):
            score, thr = d.reads.oriented(d.arrays[d.reads.name], d.threshold)
            shown = d.reads.name if d.reads.chaotic == "above" else f"-log10 {d.reads.name}"
            ax.plot(x, score - thr, style, ms=3, lw=0.8, label=f"{name}: {shown} - threshold ({d.method})")
        off = np.zeros(a.n_orbits, dtype=bool)
        off[[row["orbit"] for row in r["disagree"]]] = True
        if off.any():
            ax.plot(x[off], np.zeros(off.sum()), "o", ms=9, mfc="none", mew=1.0, color="k",
                    label=f"classes disagree ({off.sum()})")
        ax.axhline(0.0, color="k", lw=0.8, ls=":")
        ax.set_xlabel(axis_label(a, a.axes[0]["name"]))
        ax.set_ylabel("reading above its threshold (chaotic > 0)")
        _scientific(ax, "x")
        ax.legend(fontsize="x-small", loc="best", framealpha=0.85)
    else:
        raise NonschwError(f"{a.path}: agree draws maps of one or two axes")
    ax.set_title(title, fontsize="small")
    return fig
