"""Figures from results (matplotlib, Agg backend; PNG or PDF by the file's suffix), in one of
two styles (``styled``): "screen", the default, and "paper", single-column figures for a journal
(3.4 in wide, 8 pt type, TrueType fonts embedded in the PDF, 300 dpi)."""
from __future__ import annotations

import contextlib
import math
import pathlib
import re

import numpy as np

from ..errors import NonschwError
from ..files import check_output, is_our_figure, replaced_atomically
from ..indicators import transitions
from ..system import Status
from .colors import FILLED, fli_scale, status_grey


def _matplotlib():
    """matplotlib, imported without the environment's MPLBACKEND (which it checks at its import:
    a bogus one fails the import), since the figures choose Agg themselves; the variable is
    left as it was for anything else."""
    import os
    import sys

    if "matplotlib" in sys.modules or "MPLBACKEND" not in os.environ:
        import matplotlib

        return matplotlib
    saved = os.environ.pop("MPLBACKEND")
    try:
        import matplotlib
    finally:
        os.environ["MPLBACKEND"] = saved
    return matplotlib


def _pyplot():
    """pyplot with the non-interactive Agg backend, chosen before pyplot is first imported."""
    matplotlib = _matplotlib()
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


#: The figure styles: matplotlib settings over the defaults. "paper" is for a journal's single
#: column: the figures take PAPER_WIDTH inches (their own aspect ratio) and embed TrueType fonts.
STYLES = {"screen": {},
          "paper": {"font.size": 8, "axes.titlesize": 8, "axes.labelsize": 8, "xtick.labelsize": 7,
                    "ytick.labelsize": 7, "legend.fontsize": 6, "lines.markersize": 2.5, "lines.linewidth": 0.8,
                    "axes.linewidth": 0.6, "pdf.fonttype": 42, "ps.fonttype": 42, "savefig.dpi": 300}}
PAPER_WIDTH = 3.4
_style = ["screen"]  # (the style being drawn: ``styled`` sets it)


@contextlib.contextmanager
def styled(name: str):
    """Draw and write the figures made inside in style ``name`` (a key of ``STYLES``)."""
    if name not in STYLES:
        raise NonschwError(f"unknown figure style {name!r}; the styles are {', '.join(STYLES)}")
    with _pyplot().rc_context(STYLES[name]):
        _style.append(name)
        try:
            yield
        finally:
            _style.pop()


def _size(width: float, height: float) -> tuple[float, float]:
    """A figure's size: its own on screen, PAPER_WIDTH wide (same aspect) in the paper style."""
    return (PAPER_WIDTH, PAPER_WIDTH * height / width) if _style[-1] == "paper" else (width, height)


def _write(fig, path: pathlib.Path, description: str | None = None) -> None:
    """savefig with the package's name in the metadata (so ``files.is_our_figure`` knows the
    file), and a stored run's ``description`` (its spec's), written aside and moved in complete
    (``files.replaced_atomically``)."""
    pdf = path.suffix.lower() == ".pdf"
    metadata = {"Creator" if pdf else "Software": "nonschw-ti"}
    if description:
        metadata["Subject" if pdf else "Description"] = description
    with replaced_atomically(path) as tmp:
        dpi = 300 if _style[-1] == "paper" else 150
        fig.savefig(tmp, dpi=dpi, metadata=metadata, format=path.suffix.lower().lstrip("."))


def check_figure_path(path, *, overwrite: bool = False) -> pathlib.Path:
    """``path`` if a figure may be written there (.png or .pdf; an existing file only if it is a
    figure of ours, or ``overwrite``): commands check it before any work."""
    path = pathlib.Path(path)
    if path.suffix.lower() not in (".png", ".pdf"):
        raise NonschwError(f"plot file {str(path)!r} must end in .png or .pdf")
    check_output(path, overwrite=overwrite, ours=is_our_figure, what="--plot")
    return path


def save_figure(fig, path, *, overwrite: bool = False) -> pathlib.Path:
    """Write ``fig`` to ``path`` (.png or .pdf) and close it; an existing file is replaced only if
    it is a figure of ours (or ``overwrite``)."""
    path = check_figure_path(path, overwrite=overwrite)
    _write(fig, path)
    _pyplot().close(fig)
    return path


def section_figure(result, labels=None, ax=None):
    """Poincare section: r against p_r, small dots, one colour per orbit, legend with r0."""
    plt = _pyplot()
    fig = None
    if ax is None:
        fig, ax = plt.subplots(figsize=_size(5.5, 4.5), constrained_layout=True)
    pts = result.section
    for i in range(result.n):
        d = pts.points(i)
        label = labels[i] if labels is not None else f"r0 = {result.initial[i, 0]:g}"
        ax.plot(d["r"], d["p_r"], ".", ms=1.5, label=f"{label} ({d['r'].size})")
    ax.set_xlabel("$r$  [M]")
    ax.set_ylabel("$p_r$")
    ax.set_title("Poincaré section  $\\theta = \\pi/2$, $p_\\theta > 0$" if result.section is not None else "")
    ax.legend(markerscale=6, fontsize="small", loc="best")
    return fig if fig is not None else ax.figure


def fli_curve_figure(result, threshold: float = 6.0, ax=None):
    """FLI against log10 w for every orbit of a run with samples, with the threshold dashed."""
    plt = _pyplot()
    fig = None
    if ax is None:
        fig, ax = plt.subplots(figsize=_size(5.5, 4.0), constrained_layout=True)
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


# ---------------------------------------------------------------------------------------------
# Paper-style figures from stored datasets (nonschw_ti.dataset.Dataset): no re-running.

def axis_label(ds, name: str) -> str:
    """An axis' label with its units, as the dataset's system gives it (``System.label``; the
    recordings show them too)."""
    return ds.system.label(name)


def _title(ds) -> str:
    """A stored run's title, short and true for the run as it was made: its name, preset and grid
    ("map_Q_k0 (tiny): 6 x 6 over (Q, k0)"); the reading and the time are on the figure beside
    it, the spec's description in the file's metadata (``_write``)."""
    preset = ds.spec.get("preset")
    head = ds.name + (f" ({preset})" if preset else "")
    axes, parts = ds.axes, []
    if len(axes) > 1:
        parts.append(" × ".join(str(len(a["values"])) for a in axes)
                     + f" over ({', '.join(a['name'] for a in axes)})")
    elif axes:
        parts.append(f"{len(axes[0]['values'])} values of {axes[0]['name']}")
    if ds.kind != "fli":
        parts.append(f"{ds.n_orbits} orbit{'s' if ds.n_orbits != 1 else ''}")
    if ds.refine is not None:
        parts.append(f"refined in {ds.refine.levels} levels")
    return f"{head}: {', '.join(parts)}" if parts else head


def math_name(name: str) -> str:
    """A coordinate's name as mathtext: theta -> $\\theta$, p_theta -> $p_\\theta$, p_r -> $p_r$."""
    greek = {"theta": r"\theta", "tau": r"\tau", "phi": r"\phi"}
    base, _, sub = name.partition("_")
    sub = greek.get(sub, sub)
    return f"${greek.get(base, base)}_{{{sub}}}$" if sub else f"${greek.get(base, base)}$"


def _scientific(ax, *axes: str) -> None:
    """Tick labels of plain numbers with a common x10^n offset where they are small or large."""
    for which in axes:
        with contextlib.suppress(AttributeError):  # (a log or categorical axis has no offset)
            ax.ticklabel_format(axis=which, style="sci", scilimits=(-3, 4), useMathText=True)


def _span_label(ds) -> str:
    """'w = 2e+06' or 'tau = 2e+06' (runs given in proper time), with alpha when not the paper's."""
    integ = ds.spec["integrator"]
    short = lambda x: f"{x:g}".replace("e+0", "e").replace("e+", "e").replace("e-0", "e-")
    span = f"tau = {short(integ['until_tau'])}" if integ.get("until_tau") is not None else f"w = {short(integ['until'])}"
    alpha = integ.get("alpha", 0.0) or 0.0
    return span + (f", alpha = {alpha:g}" if alpha else "")


def quantity(ds) -> tuple[np.ndarray, float, str]:
    """(values (N,), threshold, label) of what a stored map or 1-D scan shows, chaotic at or
    above the threshold whichever indicator it reads: the FLI; minus log10 of SALI or GALI_2
    (``Output.oriented``: threshold 8 for 1e-8); a method without a reading (the spectrum): its
    first output and a NaN threshold."""
    if ds.reads is None:
        return ds.values, math.nan, ds.shows.name
    score, threshold = ds.scores()
    return score, threshold, "FLI" if ds.shows.name == "fli" else f"-log10 {ds.shows.name.upper()}"


def _transitions(ds):
    """Where a stored 1-D map changes classification between its computed points
    (``indicators.transitions`` on ``quantity``)."""
    if ds.kind != "fli" or len(ds.axes) != 1 or ds.reads is None:
        return []
    axis, c = ds.axes[0], ds.computed
    values, threshold, _ = quantity(ds)
    return transitions(axis["name"], np.asarray(axis["values"])[c], values[c], ds.status[c], threshold,
                       ds.sup_fli[c])


def _reading(ds) -> np.ndarray:
    """The robust reading of a stored FLI scan (borderline where FLI and sup-FLI disagree)."""
    return np.asarray(ds.reading())


def threshold_plot(ds, ax=None):
    """Indicator against the scanned parameter: dashed threshold, chaotic points marked,
    borderline points (instantaneous FLI and sup-FLI on opposite sides) drawn as open diamonds,
    the sup-FLI dotted, detected transitions annotated (1-D FLI scans; the paper's Figs. 6, 8,
    10, 12, 14)."""
    plt = _pyplot()
    fig = None
    if ax is None:
        fig, ax = plt.subplots(figsize=_size(6.0, 4.2), constrained_layout=True)
    axis = ds.axes[0]
    keep = ds.own_points
    x = np.asarray(axis["values"])[keep]
    values, thr, label = quantity(ds)
    fli = values[keep]
    ax.plot(x, fli, "-", color="0.6", lw=0.8, zorder=1)
    read = _reading(ds)[keep]
    sup = ds.sup_fli[keep]
    if np.isfinite(sup).any():
        ax.plot(x, sup, ":", color="0.45", lw=0.8, zorder=1, label="sup-FLI")
    for state, marker, color in (("regular", "o", "tab:blue"), ("chaotic", "s", "tab:red")):
        pick = read == state
        ax.plot(x[pick], fli[pick], marker, ms=3.5, color=color, label=state, zorder=2)
    edge = read == "borderline"
    if edge.any():
        ax.plot(x[edge], fli[edge], "D", ms=4.5, mfc="none", color="tab:orange", zorder=3,
                label="borderline (FLI and sup-FLI disagree)")
    bad = np.isnan(fli)
    if bad.any():
        ax.plot(x[bad], np.full(bad.sum(), thr if np.isfinite(thr) else np.nanmin(fli, initial=0.0)), "x",
                color="k", ms=4, label=f"no {label} (status not ok)")
    changed, words = _unsettled(ds)
    if changed is not None:
        ring = changed[keep]
        ax.plot(x[ring], fli[ring], "o", ms=7, mfc="none", mew=0.9, color=UNSETTLED, zorder=4, label=words)
    other, words = _step_disagreement(ds)
    if other is not None:
        ax.plot(x[other[keep]], fli[other[keep]], "^", ms=7, mfc="none", mew=0.9, color="k", zorder=4, label=words)
    if np.isfinite(thr):
        ax.axhline(thr, ls="--", color="k", lw=1.0, label=f"threshold {thr:g}")
    _mark_transitions(ax, _transitions(ds))
    ax.set_xlabel(axis_label(ds, axis["name"]))
    ax.set_ylabel(f"{label} at {_span_label(ds)} ({ds.reading_name} reading)")
    _scientific(ax, "x")
    refined = f"\n{int(keep.sum())} of {ds.n_orbits} points computed (refined)" if ds.filled.any() else ""
    ax.set_title(_title(ds) + refined, fontsize="small")
    ax.legend(fontsize="x-small", loc="best", framealpha=0.85)
    return fig if fig is not None else ax.figure


#: The colour of the rings around cells whose class changed in the last doubling ([convergence]).
UNSETTLED = "#c000c0"


def _unsettled(ds) -> tuple[np.ndarray | None, str]:
    """(cells whose class changed between the last two checkpoints, their legend label with the
    map's fraction and Wilson interval); (None, "") for a map without [convergence]."""
    if getattr(ds, "readings", None) is None:
        return None, ""
    u = ds.unsettled_fraction()
    a, b = u["between"]
    share = (f"{100 * u['fraction']:.1f} %, 95 % {100 * u['low']:.1f}-{100 * u['high']:.1f} %" if u["of"]
             else "no orbit read at both")
    return ds.unsettled(), f"class changed from {a:g} to {b:g} ({u['changed']} of {u['of']}: {share})"


def _step_disagreement(ds) -> tuple[np.ndarray | None, str]:
    """(cells whose class at sigma/2 differs from the map's, their legend label with the
    agreement and its Wilson interval); (None, "") without a sigma/2 twin."""
    if getattr(ds, "twin", None) is None:
        return None, ""
    a = ds.step_agreement()
    mask = np.zeros(ds.n_orbits, dtype=bool)
    mask[a["disagree"]] = True
    share = (f"{100 * a['fraction']:.1f} %, 95 % {100 * a['low']:.1f}-{100 * a['high']:.1f} %" if a["of"]
             else "no twin read")
    return mask, f"other class at sigma/2 ({len(a['disagree'])}; same on {a['agree']} of {a['of']}: {share})"


def _mark_transitions(ax, found: list) -> None:
    """The measured transitions: a dotted line each (one legend entry) and, on a top axis outside
    the data, its value and the state it goes to ("c" chaotic, "r" regular; "*" with a borderline
    point inside its bracket)."""
    if not found:
        return
    mids = [0.5 * (tr["between"][0] + tr["between"][1]) for tr in found]
    for k, mid in enumerate(mids):
        ax.axvline(mid, color="tab:green", lw=0.8, ls=":", label="measured transition" if k == 0 else None)
    top = ax.secondary_xaxis("top")
    top.set_xticks(mids, [f"{m:.4g} {tr['to'][0]}{'*' if tr.get('borderline') else ''}" for m, tr in zip(mids, found)],
                   fontsize="xx-small", color="tab:green", rotation=90 if len(mids) > 3 else 0)
    top.tick_params(length=2, color="tab:green")


def _ended_cells(ds, ax, x, y, status) -> list:
    """Cells whose orbit ended (captured, escaped, ...) in one grey per status; legend handles."""
    from matplotlib.colors import ListedColormap
    from matplotlib.patches import Patch

    handles = []
    for s in Status:
        if s == Status.OK:
            continue
        pick = status == int(s)
        if pick.any():
            grey = status_grey(s.label)
            ax.pcolormesh(x, y, np.ma.masked_where(~pick, np.ones(pick.shape)), shading="nearest",
                          cmap=ListedColormap([grey]), vmin=0, vmax=2, rasterized=pick.size > RASTER_CELLS)
            handles.append(Patch(facecolor=grey, edgecolor="0.2", lw=0.4, label=f"{s.label} ({int(pick.sum())})"))
    return handles


def _filled_cells(ds, ax, x, y) -> list:
    """A refined map's cells that show a coarser cell's orbit, lightly hatched; a legend handle."""
    from matplotlib.patches import Patch

    filled = ds.filled.reshape(ds.grid_shape).T
    if not filled.any():
        return []
    plt = _pyplot()
    with plt.rc_context({"hatch.color": (0.25, 0.25, 0.25, 0.35), "hatch.linewidth": 0.3}):
        ax.contourf(x, y, filled.astype(np.float64), levels=[0.5, 1.5], colors="none", hatches=["////"],
                    rasterized=filled.size > RASTER_CELLS)
    share = 100.0 * filled.sum() / filled.size
    return [Patch(facecolor=FILLED, edgecolor="0.5", hatch="////", lw=0.4,
                  label=f"filled from a coarser cell ({share:.0f} %)")]


#: Maps of more cells than this are drawn as an image inside vector figures (a PDF of a 1024^2
#: map as a million rectangles is 20 MB and takes minutes to write).
RASTER_CELLS = 128 * 128


def first_passage_picture(ds, grid: np.ndarray, scale, threshold: float | None = None) -> tuple[np.ndarray, int]:
    """The values to colour: with the first-passage reading (``stop_at_threshold``) a chaotic
    orbit's value is the threshold by construction, so its cell is drawn at the top of the scale
    (with the final reading, the grid as it is); and the number of such cells. ``grid`` is on the
    scale of ``quantity`` (``threshold`` its threshold, default the dataset's)."""
    if ds.reading_name != "first passage":
        return grid, 0
    with np.errstate(invalid="ignore"):
        chaotic = grid >= (ds.threshold if threshold is None else threshold)
    return np.where(chaotic, scale.vmax, grid), int(chaotic.sum())


def map_plot(ds, ax=None):
    """2-D FLI map with colour bar, axis labels and the threshold contour, on the shared scale
    of ``colors.fli_scale`` (diverging at the threshold, clipped at three times it); three
    classes: regular and chaotic by colour, ended orbits in one grey per status (named in the
    legend); the threshold contour only between regular and chaotic cells; borderline cells
    (instantaneous FLI and sup-FLI on opposite sides of the threshold) crossed; the filled cells
    of a refined map lightly hatched. The title says which FLI is read (final or first passage)."""
    plt = _pyplot()
    fig = None
    if ax is None:
        fig, ax = plt.subplots(figsize=_size(6.0, 4.8), constrained_layout=True)
    a0, a1 = ds.axes
    x, y = np.asarray(a0["values"]), np.asarray(a1["values"])
    values, thr, label = quantity(ds)
    grid = values.reshape(ds.grid_shape).T  # rows: axis 1
    status = ds.grid("status").T
    if np.isfinite(thr):
        scale = fli_scale(thr)
        shown, stopped = first_passage_picture(ds, grid, scale, thr)
        cmap, norm, note = scale.colormap(), scale.norm(), f"\n({scale.label})"
    else:  # (a method without a reading: its first output on a plain scale)
        shown, stopped, cmap, norm, note = grid, 0, "viridis", None, ""
    mesh = ax.pcolormesh(x, y, np.ma.masked_invalid(shown), shading="nearest", cmap=cmap,
                         norm=norm, rasterized=grid.size > RASTER_CELLS)
    handles = _ended_cells(ds, ax, x, y, np.where(np.isnan(grid), status, int(Status.OK)))
    cbar = ax.figure.colorbar(mesh, ax=ax, extend="both")
    cbar.set_label(f"{label} at {_span_label(ds)}{note}", fontsize=8)
    if np.isfinite(thr):
        if np.isfinite(grid).sum() > 3 and np.nanmin(grid) < thr < np.nanmax(grid):
            ax.contour(x, y, np.ma.masked_invalid(grid), levels=[thr], colors="k", linewidths=0.9)
        cbar.ax.axhline(thr, color="k", lw=1.5)
    handles += _filled_cells(ds, ax, x, y)
    if stopped:
        from matplotlib.patches import Patch

        handles.append(Patch(facecolor=scale.colormap()(1.0), edgecolor="0.2", lw=0.4,
                             label=f"chaotic: stopped at {ds.reads.name.upper()} {ds.threshold:g} ({stopped})"))
    edge = _reading(ds).reshape(grid.T.shape).T == "borderline"
    if edge.any():
        iy, ix = np.nonzero(edge)
        handles += ax.plot(x[ix], y[iy], "x", ms=3, mew=0.7, color="k", label=f"borderline ({edge.sum()})")
    changed, words = _unsettled(ds)
    if changed is not None:
        iy, ix = np.nonzero(changed.reshape(grid.T.shape).T)
        handles += ax.plot(x[ix], y[iy], "o", ms=3.5, mfc="none", mew=0.7, color=UNSETTLED, label=words)
    other, words = _step_disagreement(ds)
    if other is not None:
        iy, ix = np.nonzero(other.reshape(grid.T.shape).T)
        handles += ax.plot(x[ix], y[iy], "^", ms=4, mfc="none", mew=0.8, color="k", label=words)
    if handles:
        ax.legend(handles=handles, fontsize="x-small", loc="upper right", framealpha=0.8)
    ax.set_xlabel(axis_label(ds, a0["name"]))
    ax.set_ylabel(axis_label(ds, a1["name"]))
    _scientific(ax, "x", "y")
    contour = f" (black contour: threshold {thr:g})" if np.isfinite(thr) else ""
    ax.set_title(f"{_title(ds)}\n{label}, {ds.reading_name} reading{contour}", fontsize="small")
    return fig if fig is not None else ax.figure


def _panel_titles(ds) -> list[str]:
    axes = ds.axes
    if not axes:
        return [ds.name]
    mesh = np.meshgrid(*[np.asarray(a["values"]) for a in axes], indexing="ij")
    flat = [m.ravel() for m in mesh]
    return [", ".join(f"{a['name']} = {f[p]:g}" for a, f in zip(axes, flat)) for p in range(flat[0].size)]


def sections_plot(ds):
    """Sections r against p_r, one panel per grid point (shared axes), one colour per orbit,
    legend with r0 (the paper's Figs. 1c, 2, 3, 5, 7, 9, 11, 13)."""
    plt = _pyplot()
    titles = _panel_titles(ds)
    n = len(titles)
    system = ds.system
    x, px, _w, _t, _dj, plane, p_plane = system.section_names
    first = system.start_names[0]
    fig, axs = plt.subplots(1, n, figsize=_size(4.2 * n, 4.0), sharex=True, sharey=True, constrained_layout=True,
                            squeeze=False)
    for p, ax in enumerate(axs[0]):
        for _, pts in sorted(ds.sections.items()):
            if int(pts["panel"]) != p:
                continue
            ax.plot(pts[x], pts[px], ".", ms=1.2, label=f"{first} = {pts[first]:g}")
        ax.set_title(f"({chr(97 + p)}) {titles[p]}", fontsize=9)
        ax.set_xlabel(f"{math_name(x)}  [M]" if x == "r" else system.label(x))
        if p == 0:
            ax.set_ylabel(math_name(px))
        ax.legend(markerscale=6, fontsize="xx-small", loc="upper right")
    at = r"$\pi/2$" if plane == "theta" else f"{system.section_at:g}"
    fig.suptitle(f"{_title(ds)}\nPoincaré sections {math_name(plane)} = {at}, {math_name(p_plane)} > 0, "
                 f"{_span_label(ds)}", fontsize="medium")
    return fig


def curves_plot(ds):
    """Delta J against w (log), tau against w and FLI against log10 w with the threshold, for
    every orbit with stored samples (the paper's Figs. 1a, 1b, 4)."""
    plt = _pyplot()
    smp = ds.samples
    has_fli = any(np.isfinite(s["fli"]).any() for s in smp.values())
    kinds = (["dJ", "tau"] if ds.kind == "orbit" else []) + (["fli"] if has_fli else [])
    own = ds.shows if ds.shows.name != "fli" and any(ds.shows.name in s for s in smp.values()) else None
    kinds += ["own"] if own is not None else []  # (a map of SALI, GALI, ...: its own curves)
    kinds = kinds or ["dJ"]
    fig, axs = plt.subplots(1, len(kinds), figsize=_size(4.8 * len(kinds), 4.0), constrained_layout=True, squeeze=False)
    titles = _panel_titles(ds)
    for ax, kind in zip(axs[0], kinds):
        for _, s in sorted(smp.items()):
            label = (f"{s['scheme']}, sigma = {s['step']:g}" if ds.kind == "orbit" else titles[int(s["panel"])])
            w = s["w"]
            if kind == "dJ":
                keep = w > 0
                ax.loglog(w[keep], np.maximum(s["dJ"][keep], 1e-18), lw=0.8, label=label)
                ax.set_ylabel("Delta J = |H + 1/2|")
                ax.set_xlabel("w")
            elif kind == "tau":
                clock = ds.clock
                ax.plot(w, s[clock], lw=0.8, label=label)
                ax.set_ylabel("tau (proper time)" if clock == "tau" else clock)
                ax.set_xlabel("w")
            else:
                keep = w > 0
                values = s["fli"] if kind == "fli" else own.shown(s[own.name])
                ax.plot(np.log10(w[keep]), values[keep], lw=0.8, label=label)
                ax.set_xlabel("log10 w")
                ax.set_ylabel("FLI" if kind == "fli" else own.shown_label)
        if kind == "fli" and ds.shows.name == "fli":
            ax.axhline(ds.threshold, ls="--", color="k", lw=0.9, label=f"threshold {ds.threshold:g}")
        elif kind == "own" and np.isfinite(ds.threshold):
            line = float(own.shown(ds.threshold))
            ax.axhline(line, ls="--", color="k", lw=0.9, label=f"threshold {ds.threshold:g}")
        ax.legend(fontsize="xx-small")
    fig.suptitle(_title(ds), fontsize="medium")
    return fig


def dataset_figure(ds):
    """The paper-style figure for a dataset, chosen by its kind and axes."""
    if ds.kind == "fli" and len(ds.axes) == 2:
        return map_plot(ds)
    if ds.kind == "fli" and ds.samples and len(ds.axes) == 1 and len(ds.axes[0]["values"]) <= 12:
        return curves_plot(ds)  # a few orbits with FLI(w) curves (Fig. 4)
    if ds.kind == "fli":
        return threshold_plot(ds)
    if ds.kind == "section":
        return sections_plot(ds)
    return curves_plot(ds)


def export_figures(ds, out_dir=None, *, style: str = "screen") -> list:
    """Write NAME.png and NAME.pdf of ``ds`` (default: beside its MCAP file), NAME being the
    journal's file name (never the name stored inside it: a crafted one could point anywhere),
    in ``style`` (``STYLES``)."""
    out_dir = pathlib.Path(out_dir) if out_dir else ds.path.parent
    paths = []
    with styled(style):
        fig = dataset_figure(ds)
        for suffix in (".png", ".pdf"):
            path = out_dir / f"{ds.path.stem}{suffix}"
            _write(fig, path, ds.spec.get("description"))
            fig.set_layout_engine("none")  # (the PDF keeps the PNG's layout: one layout pass, not two)
            paths.append(path)
    _pyplot().close(fig)
    return paths


# ---------------------------------------------------------------------------------------------
# A stored run's figure drawn again (``nonschw-ti plot``): any per-orbit output, and the title,
# colours, range and size chosen.

def plottable_outputs(ds) -> tuple[str, ...]:
    """The per-orbit outputs a map or 1-D scan of ``ds`` can be drawn by: the declared indicator
    outputs its journal holds (some finite value), the one it is read by first."""
    from ..indicators import declared_outputs

    if ds.kind != "fli":
        return ()
    held = [n for n in declared_outputs() if n in ds.arrays and np.isfinite(ds.arrays[n]).any()]
    return tuple(sorted(held, key=lambda n: n != ds.shows.name))


def output_figure(ds, name: str):
    """The per-orbit output ``name`` of a stored map (a 2-D picture on a plain scale, with its
    colour bar) or 1-D scan (a curve against the axis), NaN cells left blank; ended orbits in
    grey as on the map."""
    from ..indicators import declared_outputs

    plt = _pyplot()
    out = declared_outputs()[name]
    values = np.asarray(ds.arrays[name], dtype=np.float64)
    label = f"{name} at {_span_label(ds)}"
    if len(ds.axes) == 2:
        fig, ax = plt.subplots(figsize=_size(6.0, 4.8), constrained_layout=True)
        a0, a1 = ds.axes
        x, y = np.asarray(a0["values"]), np.asarray(a1["values"])
        grid = values.reshape(ds.grid_shape).T
        mesh = ax.pcolormesh(x, y, np.ma.masked_invalid(grid), shading="nearest", cmap="viridis",
                             rasterized=grid.size > RASTER_CELLS)
        handles = _ended_cells(ds, ax, x, y, np.where(np.isnan(grid), ds.grid("status").T, int(Status.OK)))
        ax.figure.colorbar(mesh, ax=ax).set_label(label, fontsize=8)
        if handles:
            ax.legend(handles=handles, fontsize="x-small", loc="upper right", framealpha=0.8)
        ax.set_xlabel(axis_label(ds, a0["name"]))
        ax.set_ylabel(axis_label(ds, a1["name"]))
        _scientific(ax, "x", "y")
    else:
        fig, ax = plt.subplots(figsize=_size(6.0, 4.2), constrained_layout=True)
        keep = ds.own_points
        ax.plot(np.asarray(ds.axes[0]["values"])[keep], values[keep], ".-", color="tab:blue", lw=0.8, ms=3.5)
        ax.set_xlabel(axis_label(ds, ds.axes[0]["name"]))
        ax.set_ylabel(label)
        _scientific(ax, "x")
    ax.set_title(f"{_title(ds)}\n{out.long_name}", fontsize="small")
    return fig


@contextlib.contextmanager
def _range_error():
    try:
        yield
    except ValueError as exc:  # (matplotlib's words for a norm that cannot take the range)
        raise NonschwError(f"--range: {exc}") from None


def restyle(fig, *, title: str | None = None, cmap: str | None = None, value_range=None, size=None):
    """A figure of ``dataset_figure`` or ``output_figure`` with its title, colour map, range of
    values (a map's colours; a curve's value axis) and size (inches) replaced where given."""
    ax = fig.axes[0]
    meshes = [c for c in ax.collections if hasattr(c, "set_clim") and c.get_array() is not None]
    if cmap is not None:
        if not meshes:
            raise NonschwError("--cmap is for maps (2-D scans); this figure has no colour scale")
        from matplotlib import colormaps

        if cmap not in colormaps:
            from ..errors import did_you_mean
            raise NonschwError(f"unknown colour map {cmap!r}{did_you_mean(cmap, list(colormaps))}")
        meshes[0].set_cmap(cmap)
    if value_range is not None:
        lo, hi = value_range
        if meshes:
            norm = meshes[0].norm
            centre = getattr(norm, "vcenter", None)
            if centre is not None and not lo < centre < hi:  # (a diverging scale needs its centre inside)
                from matplotlib.colors import Normalize
                meshes[0].set_norm(Normalize(lo, hi))
            with _range_error():
                meshes[0].set_clim(lo, hi)
            bar = meshes[0].colorbar
            if bar is not None:  # (the reading's note names the clip)
                bar.set_label(re.sub(r"clipped at [^)]*", f"clipped at {lo:g} and {hi:g}", bar.ax.get_ylabel()),
                              fontsize=8)
        else:
            ax.set_ylim(lo, hi)
    if title is not None:
        if getattr(fig, "_suptitle", None) is not None:  # (sections and curves: one title over the panels)
            fig.suptitle(title, fontsize="medium")
        else:
            ax.set_title(title, fontsize="small")
    if size is not None:
        fig.set_size_inches(*size)
    return fig


def plot_journal(ds, path, *, output: str | None = None, title: str | None = None, cmap: str | None = None,
                 value_range=None, size=None, style: str = "screen", overwrite: bool = False) -> pathlib.Path:
    """Draw a stored run again (``nonschw-ti plot``) and write it to ``path`` (.png or .pdf): its
    figure (``dataset_figure``), or with ``output`` that per-orbit output of a map or 1-D scan
    (``output_figure``), restyled (``restyle``). Everything is checked before anything is drawn."""
    path = check_figure_path(path, overwrite=overwrite)
    if output is not None:
        held = plottable_outputs(ds)
        if not held:
            raise NonschwError(f"--output is for maps and 1-D scans; {ds.path.name} is a {ds.kind} run")
        if output not in held:
            from ..errors import did_you_mean
            raise NonschwError(f"{ds.path.name} holds no output {output!r}{did_you_mean(output, held)} "
                               f"(it holds {', '.join(held)})")
    if value_range is not None and not (all(map(math.isfinite, value_range)) and value_range[0] < value_range[1]):
        raise NonschwError(f"--range {value_range[0]:g},{value_range[1]:g} must be two finite values, low < high")
    if size is not None and not all(math.isfinite(v) and 0.5 <= v <= 50 for v in size):
        raise NonschwError(f"--size {size[0]:g},{size[1]:g} must be two widths in inches, each in [0.5, 50]")
    with styled(style):
        plain = output is None or (output == ds.shows.name and len(ds.axes) in (1, 2))
        fig = dataset_figure(ds) if plain else output_figure(ds, output)
        try:
            restyle(fig, title=title, cmap=cmap, value_range=value_range, size=size)
            _write(fig, path, ds.spec.get("description"))
        finally:
            _pyplot().close(fig)
    return path
