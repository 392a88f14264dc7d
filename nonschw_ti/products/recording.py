"""rerun recordings (.rrd) of stored scans, drawn to be read like the paper's figures: sections
(r, p_r) with both axes filling the view, one view per panel; 1-D scans as FLI (and MEGNO) against
the scanned value with the threshold and the transitions; maps with labelled axes and a colour
bar; Delta J / tau / FLI curves against w; a blueprint and the run's metadata.

rerun's 2-D views draw both axes on one scale and without ticks, so every 2-D plot here is a
``Transform3D`` scale on the plot's entity (the data keep their own values: hovering a point
shows r and p_r) and a frame with tick labels logged beside the data (``axes.log_frame``).

Everything is logged with ``send_columns`` or as static data, so a recording holds no
wall-clock timeline and the same dataset always gives the same recording (``export.export_rrd`` of a
stored MCAP equals what ``scan`` wrote). Timelines: ``grid`` (index along a 1-D scan) and
``w`` (the paper's time, as an integer sequence: round(w)).
"""
from __future__ import annotations

import dataclasses
import hashlib
import pathlib
import warnings

import numpy as np

from .. import files
from ..errors import NonschwError
from ..files import replaced_atomically
from ..indicators import transitions
from ..scan.dataset import Dataset
from ..system import status_counts
from .axes import INK, Frame, _rr, fmt, limits, log_frame, log_legend, nice
from .colors import FILLED, fli_scale, status_grey_name
from .plots import _panel_titles, _step_disagreement, _unsettled, axis_label, _span_label, first_passage_picture, quantity

APP_ID = files.APP_ID.decode()  # (the one definition: files.APP_ID)
#: One colour per orbit of a panel: matplotlib's default cycle, as in ``plots.sections_plot``.
PALETTE = ((31, 119, 180), (255, 127, 14), (44, 160, 44), (214, 39, 40), (148, 103, 189), (140, 86, 75),
           (227, 119, 194), (127, 127, 127), (188, 189, 34), (23, 190, 207))
GREY, WHITE = (150, 150, 150), (255, 255, 255)
REGULAR, CHAOTIC, TRANSITION, MEGNO = (31, 119, 180), (214, 39, 40), (44, 160, 44), (120, 60, 160)
BORDERLINE = (255, 127, 14)
UNSETTLED = (192, 0, 192)  # (plots.UNSETTLED: the cells whose class changed in the last doubling)
HALF_STEP = (0, 150, 0)  # the cells whose class differs at sigma/2 ([convergence] half_step)


def metadata_markdown(ds: Dataset) -> str:
    m = ds.meta
    lines = [f"# {m['name']}", "", m["description"], "",
             "| | |", "|---|---|"]
    for key in ("kind", "preset", "n_orbits", "tile_size", "state", "started", "finished", "arch", "threads",
                "package_version", "taichi_version", "numpy_version", "python_version", "platform",
                "git_commit", "spec_digest"):
        lines.append(f"| {key} | {m.get(key, '')} |")
    lines += ["", "## Spec", "", "```toml", m["spec_toml"].strip(), "```"]
    return "\n".join(lines)


def _sequence(w: np.ndarray) -> np.ndarray:
    return np.round(np.asarray(w, dtype=np.float64)).astype(np.int64)


def _label(ds: Dataset, orbit: int, store: dict) -> str:
    d = store[orbit]
    if ds.kind == "orbit":
        return f"panel{int(d['panel'])}/{d['scheme']}_step{d['step']:g}"
    first = ds.system.start_names[0]
    return f"panel{int(d['panel'])}/{first}_{d[first]:g}"


def _legend_text(ds: Dataset, d: dict) -> str:
    first = ds.system.start_names[0]
    return f"{d['scheme']}, sigma = {d['step']:g}" if ds.kind == "orbit" else f"{first} = {d[first]:g}"


# ---------------------------------------------------------------------------------------------
# The four kinds of view.


def _every_w(rrb):
    """The visible time range of sections: from the start to the cursor (points accumulate)."""
    return rrb.VisibleTimeRange("w", start=rrb.TimeRangeBoundary.infinite(),
                                end=rrb.TimeRangeBoundary.cursor_relative())


def section_scale(ds: Dataset) -> tuple[Frame, float]:
    """The frame of every section panel of ``ds`` (shared, as in ``plots.sections_plot``) and the
    scale s of p_r: a 1-2-5 number that makes s times the p_r span about the r span."""
    x, p = ds.system.section_names[:2]
    pts = [q for q in ds.sections.values() if q[x].size]
    r = np.concatenate([q[x] for q in pts]) if pts else np.array([0.0, 1.0])
    p_r = np.concatenate([q[p] for q in pts]) if pts else np.array([-1.0, 1.0])
    fr = Frame.around(r, p_r, sx=1.0, sy=1.0)
    s = nice((fr.x1 - fr.x0) / (fr.y1 - fr.y0))
    return dataclasses.replace(fr, sy=s), s


def _log_sections(rec, ds: Dataset) -> list:
    """``sections/panelP/r0_R``: each orbit's points (r, p_r) on ``w``, one colour per orbit; per
    panel a frame (r, s p_r) with its legend, and one 2-D view (another system: its own section
    coordinates, ``System.section_names``)."""
    rr, rrb = _rr()
    x, p = ds.system.section_names[:2]
    titles = _panel_titles(ds)
    fr, s = section_scale(ds)
    by_panel: dict = {}
    for o, pts in sorted(ds.sections.items()):
        by_panel.setdefault(int(pts["panel"]), []).append(o)
    views = []
    for panel, orbits in sorted(by_panel.items()):
        base = f"sections/panel{panel}"
        log_frame(rec, base, fr, ds.system.label(x) if x != "r" else "r [M]", p)
        entries = []
        for i, o in enumerate(orbits):
            pts, colour = ds.sections[o], PALETTE[i % len(PALETTE)]
            path = f"sections/{_label(ds, o, ds.sections)}"
            if pts[x].size:
                rec.send_columns(path, indexes=[rr.TimeColumn("w", sequence=_sequence(pts["w"]))],
                                 columns=rr.Points2D.columns(positions=np.stack([pts[x], pts[p]], axis=-1),
                                                             radii=np.full(pts[x].size, -1.5)))
                rec.log(path, rr.Points2D.from_fields(colors=[colour]), static=True)
            entries.append((_legend_text(ds, pts) + ("" if pts[x].size else " (no crossing)"), colour))
        log_legend(rec, base, fr, entries)
        title = titles[panel] if panel < len(titles) else f"panel {panel}"
        views.append(rrb.Spatial2DView(origin="sections", contents=[f"{base}/**"], background=WHITE,
                                       name=f"({chr(97 + panel % 26)}) {title}: section ({x}, {s:g} {p})",
                                       visual_bounds=fr.bounds(rrb, right=0.22), time_ranges=[_every_w(rrb)]))
    return views


def _log_points_plot(rec, base: str, x, y, classes, *, xlabel: str, ylabel: str, lines=()) -> Frame:
    """A scatter plot at ``base``: a grey line through the points in the order of x, the points
    coloured by class (``classes``: [(entity, legend, mask, colour)]; points without a value sit on
    the first line), horizontal ``lines`` ([(entity, legend, y, colour)]) and a legend."""
    rr, _ = _rr()
    x, y = np.asarray(x, dtype=np.float64), np.asarray(y, dtype=np.float64)
    ok = np.isfinite(y)
    fr = Frame.around(x, np.concatenate([y[ok], [v for *_, v, _ in lines]]) if ok.any() or lines else [0.0, 1.0])
    log_frame(rec, base, fr, xlabel, ylabel)
    order = np.argsort(x, kind="stable")
    runs = np.split(order, np.flatnonzero(~ok[order]))  # the line breaks where a value is missing
    strips = [np.stack([x[r[ok[r]]], y[r[ok[r]]]], -1) for r in runs if ok[r].sum() > 1]
    if strips:
        rec.log(f"{base}/line", rr.LineStrips2D(strips, radii=-0.6, colors=[GREY]), static=True)
    placed = np.where(ok, y, lines[0][2] if lines else fr.y0)
    for key, _, mask, colour in classes:
        if mask.any():
            rec.log(f"{base}/{key}", rr.Points2D(np.stack([x[mask], placed[mask]], -1), radii=-3.5, colors=[colour]),
                    static=True)
    for key, _, v, colour in lines:
        rec.log(f"{base}/{key}", rr.LineStrips2D([[[fr.x0, v], [fr.x1, v]]], radii=-0.9, colors=[colour]), static=True)
    log_legend(rec, base, fr, [(t, c) for _, t, m, c in classes if m.any()] + [(t, c) for _, t, _, c in lines])
    return fr


def _scale_of(ds: Dataset, values: np.ndarray, threshold: float):
    """The colour scale of a map (``colors.fli_scale`` at its threshold; a method without a
    reading: centred at the median of its values)."""
    if np.isfinite(threshold):
        return fli_scale(threshold)
    finite = values[np.isfinite(values)]
    return fli_scale(float(np.median(finite)) if finite.size else 0.0)


def scan_classes(ds: Dataset) -> list:
    """The point classes of a 1-D scan's plot, [(entity, legend, mask (N,), colour)]: instance k
    of ``scan/plot/<entity>`` is orbit ``np.flatnonzero(mask)[k]``."""
    fli, _, label = quantity(ds)
    shown = ds.own_points
    ok = np.isfinite(fli) & shown
    read = ds.reading()
    classes = [("regular", "regular", ok & (read == "regular"), REGULAR),
               ("chaotic", "chaotic", ok & (read == "chaotic"), CHAOTIC),
               ("borderline", "borderline (FLI and sup-FLI disagree)", ok & (read == "borderline"), BORDERLINE),
               ("no_fli", f"no {label} (not ok)", ~np.isfinite(fli) & shown, INK)]
    if ds.reads is None:  # (no reading: one class)
        classes = [("values", label, ok, REGULAR), classes[-1]]
    return classes


def _log_scan(rec, ds: Dataset) -> list:
    """A 1-D map: the exact values as scalars on ``grid`` (``scan/<output>``: the FLI, SALI, ...,
    ``scan/threshold``, ``scan/<axis>``) and the plot ``scan/plot`` (the map's quantity against
    the scanned value, threshold, transitions: ``plots.quantity``), with ``scan/megno`` where
    MEGNO is stored."""
    rr, rrb = _rr()
    ax = ds.axes[0]
    fli, thr, label = quantity(ds)
    x = np.asarray(ax["values"], dtype=np.float64)
    idx = np.arange(x.size)
    for name, values in {ds.shows.name: ds.values, "threshold": np.full(idx.size, ds.threshold), ax["name"]: x}.items():
        rec.send_columns(f"scan/{name}", indexes=[rr.TimeColumn("grid", sequence=idx)],
                         columns=rr.Scalars.columns(scalars=np.asarray(values, dtype=np.float64)))
    rec.log("scan/axis", rr.TextDocument(
        f"grid index i -> {ax['name']} = values[i], {x[0]:g} .. {x[-1]:g} ({x.size} points); "
        + (f"{label} >= {thr:g}: chaotic" if np.isfinite(thr) else f"{label}: no reading")), static=True)
    shown = ds.own_points
    xlabel = axis_label(ds, ax["name"])
    classes = scan_classes(ds)
    fr = _log_points_plot(rec, "scan/plot", x, fli, classes, xlabel=xlabel, ylabel=f"{label} at {_span_label(ds)}",
                          lines=[("threshold", f"threshold {thr:g}", thr, INK)] if np.isfinite(thr) else [])
    changed, words = _unsettled(ds)
    if changed is not None:  # [convergence]: a halo behind each point whose class changed in the last doubling
        ring = changed & shown & np.isfinite(fli)
        if ring.any():
            rec.log("scan/plot/unsettled", rr.Points2D(np.stack([x[ring], fli[ring]], -1), radii=-7.0,
                                                       colors=[UNSETTLED], draw_order=20.0), static=True)
        rec.log("scan/unsettled", rr.TextDocument(f"magenta halo: {words}"), static=True)
    found = transitions(ax["name"], x[shown], fli[shown], ds.status[shown], thr, ds.sup_fli[shown]) \
        if np.isfinite(thr) else []
    if found:
        mids = [0.5 * (t["between"][0] + t["between"][1]) for t in found]
        rec.log("scan/plot/transitions", rr.LineStrips2D([[[m, fr.y0], [m, fr.y1]] for m in mids], radii=-0.9,
                                                        colors=[TRANSITION]), static=True)
        rec.log("scan/plot/transition_labels", rr.Points2D(
            [[m, fr.y1 - fr.dy(0.03 + 0.05 * (i % 3))] for i, m in enumerate(mids)], radii=0.0, colors=[INK],
            labels=[f"{ax['name']} = {m:.4g} -> {t['to']}" for m, t in zip(mids, found)], show_labels=True),
            static=True)
    name = f"{label} vs {ax['name']} (threshold {thr:g}, {len(found)} transition{'s' * (len(found) != 1)})"
    views = [rrb.Spatial2DView(origin="scan", contents=["scan/plot/**"], name=name, background=WHITE,
                               visual_bounds=fr.bounds(rrb, right=0.2))]
    megno = ds.megno
    if np.isfinite(megno).any():
        fm = _log_points_plot(rec, "scan/megno", x, megno, [("megno", "MEGNO", np.isfinite(megno), MEGNO)],
                              xlabel=xlabel, ylabel="mean MEGNO", lines=[("two", "2: regular", 2.0, GREY)])
        views.append(rrb.Spatial2DView(origin="scan", contents=["scan/megno/**"], name=f"MEGNO vs {ax['name']}",
                                       background=WHITE, visual_bounds=fm.bounds(rrb, right=0.2)))
    return views


def _map_position(values, n: int, v, *, flip: bool = False) -> np.ndarray:
    """The image coordinate (pixel centres at i + 1/2) of the axis values ``v``."""
    a, b = float(values[0]), float(values[-1])
    f = (np.asarray(v, dtype=np.float64) - a) / (b - a) if b != a else np.full(np.shape(v), 0.5)
    return ((1 - f) if flip else f) * (n - 1) + 0.5


def threshold_edges(chaotic: np.ndarray, known: np.ndarray) -> np.ndarray:
    """The cell edges between a chaotic and a regular cell of an image, (k, 2, 2) in pixel
    coordinates (x right, y down): the threshold contour of a map, drawn cell by cell."""
    diff_x = (chaotic[:, 1:] != chaotic[:, :-1]) & known[:, 1:] & known[:, :-1]
    diff_y = (chaotic[1:, :] != chaotic[:-1, :]) & known[1:, :] & known[:-1, :]
    iy, ix = np.nonzero(diff_x)  # vertical edge at x = ix + 1 from y = iy to iy + 1
    vx = np.stack([np.stack([ix + 1, iy], -1), np.stack([ix + 1, iy + 1], -1)], 1)
    iy, ix = np.nonzero(diff_y)  # horizontal edge at y = iy + 1
    hy = np.stack([np.stack([ix, iy + 1], -1), np.stack([ix + 1, iy + 1], -1)], 1)
    return np.concatenate([vx, hy]).astype(np.float64).reshape(-1, 2, 2)


def _log_map_frame(rec, ds: Dataset, n0: int, n1: int, sy: float, scale) -> None:
    """``map/frame`` and ``map/labels``: the image's edges with ticks at axis values, and the colour
    bar ``map/colorbar`` with its labels (scene coordinates: the image is n0 wide, n1 * sy high)."""
    rr, _ = _rr()
    a0, a1 = ds.axes
    h = n1 * sy
    fr = Frame(0.0, float(n0), 0.0, h, 1.0, 1.0, (), ())
    t0, t1 = ([t for t in limits(min(a["values"]), max(a["values"]))[2] if _within(t, a["values"])]
              for a in (a0, a1))
    x = _map_position(a0["values"], n0, t0)
    y = _map_position(a1["values"], n1, t1, flip=True) * sy
    d = fr.dx(0.015)
    strips = [[[0, 0], [n0, 0], [n0, h], [0, h], [0, 0]]] + [[[v, h], [v, h + d]] for v in x] \
        + [[[0, v], [-d, v]] for v in y]
    rec.log("map/frame", rr.LineStrips2D(strips, radii=-0.75, colors=[INK]), static=True)
    cb = (n0 * 1.06, n0 * 0.05)  # the colour bar's left edge and width
    rec.log("map/colorbar", rr.Image(scale.rgb(np.linspace(scale.vmax, scale.vmin, 256))[:, None, :]), static=True)
    rec.log("map/colorbar", rr.Transform3D(translation=[cb[0], 0.0, 0.0], scale=[cb[1], h / 256, 1.0]), static=True)
    at = [h * (scale.vmax - v) / (scale.vmax - scale.vmin) for v in (scale.vmax, scale.centre, scale.vmin)]
    pos = ([[v, h + fr.dx(0.03)] for v in x] + [[-fr.dx(0.07), v - fr.dx(0.012)] for v in y]
           + [[n0 / 2, h + fr.dx(0.09)], [-fr.dx(0.07), -fr.dx(0.06)]]
           + [[cb[0] + cb[1] + fr.dx(0.09), v - fr.dx(0.012)] for v in at]
           + [[cb[0] + cb[1] + fr.dx(0.09), h + fr.dx(0.03)]])
    labels = ([fmt(v) for v in t0] + [fmt(v) for v in t1]
              + [axis_label(ds, a0["name"]), axis_label(ds, a1["name"])]
              + [f">= {scale.vmax:g}", f"{scale.centre:g} threshold", f"<= {scale.vmin:g}", "grey: no value (ended)"])
    rec.log("map/labels", rr.Points2D(pos, radii=0.0, colors=[INK], labels=labels, show_labels=True), static=True)


def _within(t: float, values) -> bool:
    lo, hi = sorted((float(values[0]), float(values[-1])))
    return lo - 1e-9 * (hi - lo) <= t <= hi + 1e-9 * (hi - lo)


def _ended_words(ds: Dataset) -> str:
    """What the greys of a map mean, with the count of each."""
    counts = status_counts(ds.status[ds.present & np.isnan(ds.values)])  # (the map's own output: SALI, GALI_2, ...)
    if not counts:
        return "no orbit ended early"
    return "ended orbits: " + ", ".join(f"{label} {n} ({status_grey_name(label)})" for label, n in counts.items())


def _filled_words(ds: Dataset, filled: np.ndarray) -> str:
    if not filled.any():
        return "every cell computed"
    return (f"refined map: {int(ds.computed.sum())} of {ds.n_orbits} cells computed; the veiled cells "
            f"(map/filled, {100.0 * filled.sum() / filled.size:.0f} %) show a coarser cell's orbit\n")


def map_rgb(ds: Dataset, img=None, scale=None, thr=None) -> tuple[np.ndarray, int]:
    """The map's picture (n1, n0, 3) as ``map/image`` shows it (axis 0 along x, axis 1 upwards),
    and the number of chaotic cells drawn at the top of the scale (first passage)."""
    if img is None:
        values, thr, _ = quantity(ds)
        img = values.reshape(ds.grid_shape).T[::-1]
        scale = _scale_of(ds, img, thr)
    shown, stopped = first_passage_picture(ds, img, scale, thr)  # (first passage: chaotic at the top of the scale)
    return scale.rgb(shown, ds.grid("status").T[::-1]), stopped


def _log_map(rec, ds: Dataset):
    """Log a 2-D map (``map/<output>``: the FLI, SALI, ... as stored; ``map/image`` of its
    ``plots.quantity`` on the scale of ``colors.fli_scale`` with a colour bar, labelled edges and
    the threshold contour ``map/contour``, ``map/classification``, ``map/axes``) and return its view."""
    rr, rrb = _rr()
    (a0, a1), (values, thr, label) = ds.axes, quantity(ds)
    img = values.reshape(ds.grid_shape).T[::-1]  # (n0, n1) -> axis 0 along x, axis 1 along y (upwards)
    n1, n0 = img.shape
    sy = n0 / n1  # pixels drawn n0 / n1 times as high as wide: the map is square
    fin = img[np.isfinite(img)]
    scale = _scale_of(ds, img, thr)  # the same scale as plots.map_plot
    rec.log(f"map/{ds.shows.name}", rr.Tensor(ds.grid(ds.shows.name).T[::-1],
                                              dim_names=[f"{a1['name']} (down)", a0["name"]]), static=True)
    rgb, stopped = map_rgb(ds, img, scale, thr)
    rec.log("map/image", rr.Image(rgb), static=True)
    rec.log("map/image", rr.Transform3D(scale=[1.0, sy, 1.0]), static=True)
    filled = ds.filled.reshape(ds.grid_shape).T[::-1]
    if filled.any():  # a refined map: a light veil over the cells that show a coarser cell's orbit
        veil = np.zeros(filled.shape + (4,), dtype=np.uint8)
        veil[filled] = (np.asarray(FILLED) * 255).round().astype(np.uint8)
        rec.log("map/filled", rr.Image(veil, draw_order=5.0), static=True)
        rec.log("map/filled", rr.Transform3D(scale=[1.0, sy, 1.0]), static=True)
    with np.errstate(invalid="ignore"):
        chaotic = np.where(np.isnan(img), 0.5, (img >= thr).astype(np.float64))  # (no reading: all regular)
    rec.log("map/classification", rr.Image((np.stack([chaotic, 0.2 + 0 * chaotic, 1 - chaotic], -1) * 255)
                                           .round().astype(np.uint8)), static=True)
    edges = threshold_edges(img >= thr, np.isfinite(img)) * [1.0, sy] if np.isfinite(thr) else np.zeros((0, 2, 2))
    if edges.size:
        rec.log("map/contour", rr.LineStrips2D(edges, radii=-0.9, colors=[INK]), static=True)
    edge = (ds.reading().reshape(ds.grid_shape).T[::-1] == "borderline")  # the same pixels as img
    if edge.any():
        iy, ix = np.nonzero(edge)
        rec.log("map/borderline", rr.Points2D(np.stack([ix + 0.5, (iy + 0.5) * sy], -1), radii=-2.5,
                                              colors=[INK]), static=True)
    changed, words = _unsettled(ds)
    if changed is not None and changed.any():  # [convergence]: rings on the cells whose class changed
        iy, ix = np.nonzero(changed.reshape(ds.grid_shape).T[::-1])
        rec.log("map/unsettled", rr.Points2D(np.stack([ix + 0.5, (iy + 0.5) * sy], -1), radii=-3.5,
                                             colors=[UNSETTLED]), static=True)
    other, other_words = _step_disagreement(ds)
    if other is not None and other.any():  # [convergence] half_step: the cells whose class differs at sigma/2
        iy, ix = np.nonzero(other.reshape(ds.grid_shape).T[::-1])
        rec.log("map/half_step", rr.Points2D(np.stack([ix + 0.5, (iy + 0.5) * sy], -1), radii=-3.0,
                                             colors=[HALF_STEP]), static=True)
    _log_map_frame(rec, ds, n0, n1, sy, scale)
    values = f"{fin.min():.3g} .. {fin.max():.3g}" if fin.size else "none"
    rec.log("map/axes", rr.TextDocument(
        f"x: {a0['name']} from {a0['values'][0]:g} to {a0['values'][-1]:g} ({len(a0['values'])})\n"
        f"y: {a1['name']} from {a1['values'][0]:g} (bottom) to {a1['values'][-1]:g} (top) ({len(a1['values'])})\n"
        f"{label} colour range {scale.description}; {_ended_words(ds)}; {label} values {values}; "
        f"{ds.reading_name} reading" + (f" (the {stopped} chaotic cells stopped at the threshold are drawn "
                                         f"at the top of the scale)" if stopped else "") + f"\n{_filled_words(ds, filled)}"
        + (f"black line: the threshold {thr:g} between neighbouring cells\n"
           f"classification: red chaotic ({label} >= {thr:g}), blue regular; black dots: borderline (FLI and "
           f"sup-FLI on opposite sides of the threshold), {int(edge.sum())} cells" if np.isfinite(thr) else
           f"no reading ({ds.method} has none): the colours are centred at the median {scale.centre:g}")
        + (f"\nmagenta dots: {words}" if changed is not None else "")
        + (f"\ngreen dots (map/half_step): {other_words}" if other is not None else "")),
        static=True)
    name = f"{label} map at {_span_label(ds)} ({scale.vmin:g} .. {scale.vmax:g}, white at {scale.centre:g})"
    contents = ["map/image", "map/filled", "map/contour", "map/borderline", "map/unsettled", "map/half_step", "map/frame",
                "map/labels", "map/colorbar", "map/explored", "map/cells"]
    view = rrb.Spatial2DView(origin="map", name=name, contents=contents, background=WHITE,
                             visual_bounds=rrb.VisualBounds2D(x_range=[-0.17 * n0, 1.33 * n0],
                                                              y_range=[-0.08 * n0, 1.16 * n0]))
    return rrb.Vertical(view, rrb.TextDocumentView(origin="map/axes", name="axes"), row_shares=[5, 1])


def _log_curves(rec, ds: Dataset) -> list:
    """``curves/dJ|tau|fli/panelP/...``: the samples as scalars on ``w``, named and coloured per
    orbit; ``curves/log10_dJ/...`` the same Delta J in log10 (the view shows that one: the schemes
    differ by orders of magnitude). One time-series view each, over the whole run."""
    rr, rrb = _rr()
    titles = _panel_titles(ds)
    shown, w_max = set(), 0
    for i, (o, smp) in enumerate(sorted(ds.samples.items())):
        label = _label(ds, o, ds.samples)
        panel = int(smp["panel"])
        title = titles[panel] if panel < len(titles) else f"panel {panel}"
        first, clock = ds.system.start_names[0], ds.clock
        name = _legend_text(ds, smp) if ds.kind == "orbit" else \
            title if f"{first} =" in title else f"{title}, {first} = {smp[first]:g}"
        seq = [rr.TimeColumn("w", sequence=_sequence(smp["w"]))]
        w_max = max(w_max, int(_sequence(smp["w"]).max(initial=0)))
        dj = np.asarray(smp["dJ"], dtype=np.float64)
        with np.errstate(divide="ignore", invalid="ignore"):
            columns = {"dJ": dj, "log10_dJ": np.where(dj > 0, np.log10(dj), np.nan), "tau": smp[clock],
                       "fli": smp["fli"], **_indicator_curves(ds, smp)}
        for key, values in columns.items():
            values = np.asarray(values, dtype=np.float64)
            if np.isfinite(values).any():
                rec.send_columns(f"curves/{key}/{label}", indexes=seq, columns=rr.Scalars.columns(scalars=values))
                rec.log(f"curves/{key}/{label}", rr.SeriesLines(names=name, colors=[PALETTE[i % len(PALETTE)]],
                                                                 widths=2.0), static=True)
                shown.add(key)
    if "fli" in shown:
        rec.send_columns("curves/fli/threshold", indexes=[rr.TimeColumn("w", sequence=[0, w_max])],
                         columns=rr.Scalars.columns(scalars=[ds.threshold, ds.threshold]))
        rec.log("curves/fli/threshold", rr.SeriesLines(names=f"threshold {ds.threshold:g}", colors=[INK]),
                static=True)
    whole = rrb.TimeAxis(view_range=rrb.TimeRange(start=rrb.TimeRangeBoundary.absolute(seq=0),
                                                  end=rrb.TimeRangeBoundary.absolute(seq=max(w_max, 1))))
    titles = [("log10_dJ", "log10 Delta J = log10 |H + 1/2| vs w"), ("tau", "tau (proper time) vs w"), ("fli", "FLI vs w")]
    titles += [(key, f"{key.replace('log10_', 'log10 ')} vs w") for key in sorted(shown) if key not in dict(titles)
               and key not in ("dJ", "log10_dJ", "tau", "fli")]
    return [rrb.TimeSeriesView(origin=f"curves/{key}", name=title, axis_x=whole) for key, title in titles
            if key in shown]


def _indicator_curves(ds: Dataset, smp: dict) -> dict:
    """The samples of the newer outputs with a history column (SALI, GALI_k, the spectrum) as
    ``plots.curves_plot`` shows them: log10 of those read below a threshold."""
    from ..indicators import declared_outputs

    out = {}
    for name, o in declared_outputs().items():
        if o.history and name in smp and name not in ("fli", "megno"):
            out[f"log10_{name}" if o.log_scale else name] = o.shown(smp[name])
    return out


def build_recording(ds: Dataset, path) -> pathlib.Path:
    """Write the recording of ``ds`` to ``path`` (.rrd) and return the path."""
    path = pathlib.Path(path)
    with replaced_atomically(path) as tmp:  # an old recording is replaced only by a complete one
        try:
            _write_recording(ds, tmp)
        except RuntimeError as exc:  # rerun's file writer stopped (disk full, file-size limit, ...)
            raise NonschwError(f"{path.name}: the recording could not be written ({exc}; disk full or a "
                               f"file-size limit?)") from None
        _check_complete(tmp, path.name)
    return path


def _check_complete(path: pathlib.Path, name: str) -> None:
    """Read a just-written recording (``path``, to become ``name``) back to its end: a write that
    hit a full disk or a file-size limit (which rerun's writer reports only in its log) leaves a
    file that does not read whole."""
    problem = unreadable(path)
    if problem:
        raise NonschwError(f"{name}: the recording could not be written completely: it {problem} (disk full or "
                           f"a file-size limit?)")


def unreadable(path: pathlib.Path) -> str | None:
    """Why the recording at ``path`` does not read to its end with rerun's reader, None if it does."""
    rr, _ = _rr()
    try:
        size = path.stat().st_size
        with warnings.catch_warnings(record=True) as said:
            warnings.simplefilter("always")
            n = sum(1 for _ in rr.chunk.RrdReader(str(path)).stream().to_chunks())
    except Exception as exc:  # noqa: BLE001 - rerun raises its own errors for a damaged file
        return f"does not read to its end ({type(exc).__name__})"
    # rerun >= 0.47 reads a cut file as far as it goes and only warns that the footer (the
    # manifest written last, since rerun 0.41 at least) is missing: no footer, not whole
    if any("no footer" in str(w.message) for w in said):
        return "does not read to its end (no footer)"
    return "is empty" if n == 0 or size == 0 else None


def recording_id(ds: Dataset) -> str:
    """The recording id of ``ds``'s recording: its name and a digest of what the recording shows
    (the data digest and the metadata document), so that ``view`` can tell a recording that is
    up to date with its journal from one that is not (``files.recording_id`` reads it back)."""
    shown = hashlib.sha256(f"{ds.digest}\n{metadata_markdown(ds)}".encode()).hexdigest()
    return f"{ds.name[:64]}-{shown[:24]}"


def _write_recording(ds: Dataset, path: pathlib.Path, extra=None) -> None:
    path.write_bytes(recording_image(ds, extra))


def recording_image(ds: Dataset, extra=None) -> bytes:
    """The recording of ``ds`` as .rrd bytes; ``extra(rec)`` logs more and returns its views
    (the explorer's cells, ``explore.log_cells``), shown beside the others."""
    return stream_image(ds, lambda rec: log_recording(rec, ds, extra))


def stream_image(ds: Dataset, log) -> bytes:
    """What ``log(rec)`` logs into a stream of ``ds``'s recording (its application and recording
    id), as .rrd bytes: the whole recording, or an update of one that a viewer holds."""
    rr, _ = _rr()
    rec = rr.RecordingStream(APP_ID, recording_id=recording_id(ds),
                             make_default=False, make_thread_default=False)
    # Made in memory, then written as plain bytes: rerun's file sink that meets a full disk
    # blocks its flush for ever (and a file-size limit only reaches its log).
    memory = rec.memory_recording()
    log(rec)
    rec.flush()
    image = memory.drain_as_bytes()
    rec.disconnect()
    return image


def log_recording(rec, ds: Dataset, extra=None, *, views=None) -> list:
    """Log the recording of ``ds`` into the stream ``rec`` with its blueprint (``extra``: as
    ``recording_image``) and return the views of ``ds``'s own data. ``views``: those views, from
    an earlier call whose data the viewer already holds (an interactive viewer's update): then
    only ``extra`` and the blueprint are logged, not the data again."""
    rr, rrb = _rr()
    if views is None:
        rec.log("meta", rr.TextDocument(metadata_markdown(ds), media_type=rr.MediaType.MARKDOWN), static=True)
        views = []
        if ds.kind == "fli" and len(ds.axes) == 1:
            views.append(_column(rrb, _log_scan(rec, ds)))
        elif ds.kind == "fli" and len(ds.axes) == 2:
            views.append(_log_map(rec, ds))
        if ds.sections:
            views += _log_sections(rec, ds)
        if ds.samples:
            views.append(_column(rrb, _log_curves(rec, ds)))
        views = [v for v in views if v is not None]
    shown = list(views)
    if extra is not None and (more := _column(rrb, extra(rec))) is not None:
        shown.append(more)
    layout = rrb.Horizontal(*shown, rrb.TextDocumentView(origin="meta", name="metadata"),
                            column_shares=[2.0] * len(shown) + [1.0])
    parts = [layout] if ds.sections or ds.samples or len(ds.axes) == 1 else [layout, rrb.TimePanel(state="hidden")]
    rec.send_blueprint(rrb.Blueprint(*parts, collapse_panels=True), make_active=True)
    return views


def _column(rrb, views: list):
    """One view, or several stacked; None for none."""
    return None if not views else views[0] if len(views) == 1 else rrb.Vertical(*views)



def read_recording(path) -> dict:
    """The logged data of an .rrd as {entity path: {column: list}} (row ids and the recording's
    start-time property left out), read with rerun's own ``RrdReader``."""
    rr, _ = _rr()
    out: dict = {}
    for chunk in rr.chunk.RrdReader(str(path)).stream().to_chunks():
        if chunk.entity_path.startswith("/__properties"):
            continue
        data = chunk.to_record_batch().to_pydict()
        data.pop("rerun.controls.RowId", None)
        entry = out.setdefault(chunk.entity_path, {})
        for col, values in data.items():
            entry.setdefault(col, []).extend(values)
    return out
