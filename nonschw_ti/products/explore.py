"""From a map to its orbits: cells of a stored scan integrated again with the scan's own settings
(``scan.tile.rerun_orbit``), with their Poincare sections and indicator histories, checked bit
for bit against the journal, and logged beside the map in one recording.

``cell_orbit(ds, spec, cell)`` is one cell (no rerun); ``Explorer`` keeps the cells it has
integrated (a cell asked again is not run again) and writes them with the map into an .rrd
(``Explorer.write``). The interactive viewer (select a cell, see its orbit) builds on these.
"""
from __future__ import annotations

import dataclasses
import math
import pathlib

import numpy as np

from ..errors import NonschwError
from ..files import replaced_atomically
from ..scan.dataset import Dataset
from ..scan.spec_toml import spec_from_meta
from ..scan.tile import rerun_orbit
from .axes import Frame, log_frame, log_legend, nice

#: History rows and section points kept per explored orbit.
SAMPLES = 2000
CAPACITY = 20_000


@dataclasses.dataclass(frozen=True)
class CellOrbit:
    """One explored cell: where it lies, its orbit's section and history, and its outputs
    recomputed beside the journal's (``same``: equal bit for bit; None for a refined map's cell
    that shows a coarser cell's orbit, which has no stored orbit of its own)."""

    cell: int
    coordinates: dict
    section: dict
    history: dict
    outputs: dict
    stored: dict
    same: bool | None
    status: int
    wall_s: float


def cell_orbit(ds: Dataset, spec, cell: int, *, samples: int = SAMPLES, capacity: int = CAPACITY,
               threads: int | None = None) -> CellOrbit:
    """Integrate the orbit of ``cell`` of ``ds`` (whose spec is ``spec``) again, keeping its
    section crossings and about ``samples`` history rows."""
    if ds.kind != "fli":
        raise NonschwError(f"{ds.path}: explore reads maps and 1-D scans (kind fli), not a {ds.kind} run")
    if not 0 <= cell < ds.n_orbits:
        raise NonschwError(f"cell {cell} is not in {ds.name} (0..{ds.n_orbits - 1})")
    res = rerun_orbit(spec, cell, samples=samples, capacity=capacity, threads=threads)
    outputs = {name: float(values[0]) for name, values in res.outputs.items()}
    own = bool(ds.computed[cell])
    stored = {name: float(ds.arrays[name][cell]) for name in outputs if name in ds.arrays} if own else {}
    same = None if not own else all(_same(outputs[k], v) for k, v in stored.items()) and \
        int(res.status[0]) == int(ds.status[cell]) and int(res.steps[0]) == int(ds.steps[cell])
    history = {k: v[0, :int(res.history_count[0])].copy() for k, v in res.history.items()}
    return CellOrbit(cell=cell, coordinates={a["name"]: float(ds.arrays[a["name"]][cell]) for a in ds.axes},
                     section=res.section.points(0), history=history, outputs=outputs, stored=stored, same=same,
                     status=int(res.status[0]), wall_s=float(res.wall_s))


def _same(a: float, b: float) -> bool:
    return a == b or (math.isnan(a) and math.isnan(b))


class Explorer:
    """The cells of one stored map, integrated on demand and kept."""

    def __init__(self, ds: Dataset, *, threads: int | None = None):
        if ds.kind != "fli":
            raise NonschwError(f"{ds.path}: explore reads maps and 1-D scans (kind fli), not a {ds.kind} run")
        self.ds, self.spec, self.threads = ds, spec_from_meta(ds.meta), threads
        self.cells: dict[int, CellOrbit] = {}
        self._views = None  # (the map's views, once its data is logged: Explorer.log)

    def cell_at(self, *values: float) -> int:
        """The cell nearest to the axis values given (one per axis)."""
        if len(values) != len(self.ds.axes):
            raise NonschwError(f"give one value per axis ({', '.join(a['name'] for a in self.ds.axes)})")
        index = [int(np.argmin(np.abs(np.asarray(a["values"]) - v))) for a, v in zip(self.ds.axes, values)]
        return int(np.ravel_multi_index(index, self.ds.grid_shape))

    def orbit(self, cell: int) -> CellOrbit:
        if cell not in self.cells:
            self.cells[cell] = cell_orbit(self.ds, self.spec, cell, threads=self.threads)
        return self.cells[cell]

    def select(self, cell: int, show) -> CellOrbit:
        """The interactive viewers' selection of ``cell``: ``show(fresh, status)`` says
        "integrating ..." first (a cell not run before), then shows the cell (``fresh``: the new
        one, whose histories the viewer does not hold yet)."""
        known = cell in self.cells
        if not known:
            show((), f"integrating cell {cell} ({cell_label(self.ds, cell)}) ...")
        o = self.orbit(cell)
        show(() if known else (cell,), describe(self.ds, o) + f" ({o.wall_s:.2f} s)")
        return o

    def log(self, rec, fresh=(), status: str = "") -> None:
        """Log an interactive viewer's recording into ``rec``: the first time the map with its
        click targets (``log_cell_targets``) and the explored cells; after that only the cells
        (histories of ``fresh`` only: the new ones) and the layout, since the viewer holds the
        rest. One Explorer feeds one viewer: every update goes to the recording the first went to."""
        from .recording import log_recording

        def cells(r):
            if self._views is None:
                log_cell_targets(r, self.ds)
            return log_cells(r, self.ds, list(self.cells.values()), fresh=fresh, status=status)

        self._views = log_recording(rec, self.ds, cells, views=self._views)

    def write(self, path) -> pathlib.Path:
        """The map's recording with the explored cells beside it (``log_cells``)."""
        from .recording import _check_complete, _write_recording

        path = pathlib.Path(path)
        orbits = list(self.cells.values())
        with replaced_atomically(path) as tmp:
            _write_recording(self.ds, tmp, extra=lambda rec: log_cells(rec, self.ds, orbits))
            _check_complete(tmp, path.name)
        return path


def cell_label(ds: Dataset, cell: "int | CellOrbit") -> str:
    """Where a cell lies: its axis values ("Q = 0.0004, k0 = 0.008")."""
    cell = cell.cell if isinstance(cell, CellOrbit) else int(cell)
    return ", ".join(f"{a['name']} = {float(ds.arrays[a['name']][cell]):.6g}" for a in ds.axes)


def describe(ds: Dataset, o: CellOrbit) -> str:
    """One line on an explored cell: where it lies, its value, and how it compares with the journal."""
    same = "no stored orbit of its own (a refined map's filled cell)" if o.same is None else \
        "bit for bit as in the journal" if o.same else "DIFFERENT from the journal"
    return (f"cell {o.cell} ({cell_label(ds, o)}): {ds.shows.name} {o.outputs.get(ds.shows.name, math.nan):.10g}, "
            f"{same}")


def log_cells(rec, ds: Dataset, orbits: list[CellOrbit], *, fresh=None, status: str = "") -> list:
    """Log the explored cells (``explore/section/plot/cellN`` their sections to scale, as ``view``
    draws them; ``explore/<output>/cellN`` the indicator against w with the threshold,
    ``explore/log10_dJ/cellN``, ``explore/cells`` the table under a ``status`` line,
    ``map/explored`` their places on the map) and return their views. The histories are logged
    for the cells in ``fresh`` only (default: all), so that a viewer already holding the others
    is sent the new one."""
    from .recording import PALETTE, _rr

    rr, rrb = _rr()
    fresh = {o.cell for o in orbits} if fresh is None else set(fresh)
    system = ds.system
    x, p = system.section_names[:2]
    colours = [PALETTE[i % len(PALETTE)] for i in range(len(orbits))]
    shown = ds.shows.name
    pts = [o.section for o in orbits if o.section[x].size]
    fx = np.concatenate([q[x] for q in pts]) if pts else np.array([0.0, 1.0])
    fp = np.concatenate([q[p] for q in pts]) if pts else np.array([-1.0, 1.0])
    fr = Frame.around(fx, fp, sx=1.0, sy=1.0)
    s = nice((fr.x1 - fr.x0) / (fr.y1 - fr.y0))
    fr = dataclasses.replace(fr, sy=s)
    log_frame(rec, "explore/section/plot", fr, system.label(x), p)
    entries = []
    for o, colour in zip(orbits, colours):
        sec = o.section
        entries.append((f"cell {o.cell}" + ("" if sec[x].size else " (no crossing)"), colour))
        if o.cell not in fresh:
            continue
        if sec[x].size:
            rec.log(f"explore/section/plot/cell{o.cell}", rr.Points2D(np.stack([sec[x], sec[p]], -1), radii=-1.5,
                                                                 colors=[colour]), static=True)
        w = np.asarray(o.history["w"], dtype=np.float64)
        seq = [rr.TimeColumn("w", sequence=np.round(w).astype(np.int64))]
        curve = o.history.get(shown)
        if curve is not None:
            values = ds.shows.shown(np.asarray(curve, dtype=np.float64))
            rec.send_columns(f"explore/{shown}/cell{o.cell}", indexes=seq, columns=rr.Scalars.columns(scalars=values))
            rec.log(f"explore/{shown}/cell{o.cell}", rr.SeriesLines(names=f"cell {o.cell}", colors=[colour]),
                    static=True)
        if shown == "fli" and curve is not None:  # the sup-FLI so far (of the samples; the table: of every step)
            running = np.fmax.accumulate(np.asarray(curve, dtype=np.float64))
            rec.send_columns(f"explore/fli/cell{o.cell}_sup", indexes=seq, columns=rr.Scalars.columns(scalars=running))
            rec.log(f"explore/fli/cell{o.cell}_sup", rr.SeriesLines(names=f"cell {o.cell} sup-FLI", colors=[colour],
                                                                    widths=0.6), static=True)
        dj = np.asarray(o.history["dJ"], dtype=np.float64)
        with np.errstate(divide="ignore", invalid="ignore"):
            rec.send_columns(f"explore/log10_dJ/cell{o.cell}", indexes=seq,
                             columns=rr.Scalars.columns(scalars=np.where(dj > 0, np.log10(dj), np.nan)))
        rec.log(f"explore/log10_dJ/cell{o.cell}", rr.SeriesLines(names=f"cell {o.cell}", colors=[colour]), static=True)
    log_legend(rec, "explore/section/plot", fr, entries)
    w_max = max((int(np.round(np.max(o.history["w"], initial=0.0))) for o in orbits), default=1)
    if np.isfinite(ds.threshold):
        line = float(ds.shows.shown(ds.threshold))
        rec.send_columns(f"explore/{shown}/threshold", indexes=[rr.TimeColumn("w", sequence=[0, max(w_max, 1)])],
                         columns=rr.Scalars.columns(scalars=[line, line]))
        rec.log(f"explore/{shown}/threshold", rr.SeriesLines(names=f"threshold {ds.threshold:g}", colors=[(0, 0, 0)],
                                                             widths=2.0), static=True)
    rec.log("explore/cells", rr.TextDocument((f"**{status}**\n\n" if status else "") + cells_markdown(ds, orbits),
                                             media_type=rr.MediaType.MARKDOWN), static=True)
    if orbits:
        _mark_cells(rec, ds, orbits, colours)
    label = ds.shows.shown_label if shown != "fli" else "FLI"
    whole = rrb.TimeAxis(view_range=rrb.TimeRange(start=rrb.TimeRangeBoundary.absolute(seq=0),
                                                  end=rrb.TimeRangeBoundary.absolute(seq=max(w_max, 1))))
    return [rrb.Vertical(
        rrb.Spatial2DView(origin="explore/section", name=f"sections of the explored cells ({x}, {s:g} {p})",
                          background=(255, 255, 255), visual_bounds=fr.bounds(rrb, right=0.35)),
        rrb.TimeSeriesView(origin=f"explore/{shown}", name=f"{label} vs w", axis_x=whole),
        rrb.TimeSeriesView(origin="explore/log10_dJ", name="log10 |H - energy| vs w", axis_x=whole),
        rrb.TextDocumentView(origin="explore/cells", name="explored cells"), row_shares=[3.0, 2.0, 1.5, 1.5])]


def log_cell_targets(rec, ds: Dataset) -> None:
    """``map/cells``: a small dot at the centre of each cell of a 2-D map, in the cell's own
    colour (the map looks as it did), instance i at cell i. A click on a cell's centre selects
    that instance: a new selection, which the viewer reports even where the image itself was
    selected last (a second click on the image would select the same entity again, which it
    does not report until an update of the recording has cleared the selection). Drawn above
    the image, below the veil of filled cells and the threshold contour. Nothing for a 1-D scan."""
    from .recording import _rr, map_rgb

    if len(ds.axes) != 2:
        return
    rr, _ = _rr()
    n0, n1 = ds.grid_shape
    sy = n0 / n1
    i, j = np.unravel_index(np.arange(ds.n_orbits), ds.grid_shape)
    row = n1 - 1 - j  # (the picture's rows run downwards)
    rec.log("map/cells", rr.Points2D(np.stack([i + 0.5, (row + 0.5) * sy], -1), radii=0.2 * min(1.0, sy),
                                     colors=map_rgb(ds)[0][row, i], draw_order=0.0), static=True)


def _mark_cells(rec, ds: Dataset, orbits: list[CellOrbit], colours: list) -> None:
    """``map/explored``: a ring at each explored cell of a 2-D map (the map's pixel coordinates)."""
    from .recording import _rr

    rr, _ = _rr()

    if len(ds.axes) != 2:
        return
    n0, n1 = ds.grid_shape
    sy = n0 / n1
    at = np.array([np.unravel_index(o.cell, ds.grid_shape) for o in orbits])
    pos = np.stack([at[:, 0] + 0.5, (n1 - 1 - at[:, 1] + 0.5) * sy], -1)
    rec.log("map/explored", rr.Points2D(pos, radii=-6.0, colors=colours, labels=[f"cell {o.cell}" for o in orbits],
                                        draw_order=20.0), static=True)


def selected_cell(ds: Dataset, event) -> int | None:
    """The cell a viewer event (``rerun``'s ``SelectionChangeEvent``) selects: on a 2-D map, where
    the click hit it, else the instance of ``map/cells`` it picked; on a 1-D scan, the point of
    its plot (``recording.scan_classes``); None for any other event."""
    from rerun._event import EntitySelectionItem, SelectionChangeEvent

    from .recording import scan_classes

    if not isinstance(event, SelectionChangeEvent):
        return None
    classes = {f"/scan/plot/{key}": np.flatnonzero(mask) for key, _, mask, _ in scan_classes(ds)} \
        if ds.kind == "fli" and len(ds.axes) == 1 else {}
    for item in event.items:
        if not isinstance(item, EntitySelectionItem):
            continue
        if item.entity_path in classes and item.instance_id is not None \
                and 0 <= item.instance_id < classes[item.entity_path].size:
            return int(classes[item.entity_path][item.instance_id])
        if item.entity_path.startswith("/map/") and item.position and None not in item.position[:2]:
            return cell_at_position(ds, item.position[0], item.position[1])
        if item.entity_path == "/map/cells" and item.instance_id is not None and 0 <= item.instance_id < ds.n_orbits:
            return int(item.instance_id)
    return None


def cell_at_position(ds: Dataset, x: float, y: float) -> int | None:
    """The cell under the map view's scene coordinates (x right, y down; the map's pixels: cell
    i of the first axis at x in [i, i + 1), the second axis upwards, each row sy high)."""
    if ds.kind != "fli" or len(ds.axes) != 2:
        return None
    n0, n1 = ds.grid_shape
    sy = n0 / n1
    i, row = int(math.floor(x)), int(math.floor(y / sy))
    if not (0 <= i < n0 and 0 <= row < n1):
        return None
    return int(np.ravel_multi_index((i, n1 - 1 - row), ds.grid_shape))


def explore_widget(ds: Dataset, *, width: int = 1400, height: int = 800, threads: int | None = None):
    """The explorer in a Jupyter notebook: rerun's notebook viewer (the ``explore`` extra) on the
    map; each cell selected there is integrated in the kernel and logged beside the map. Returns
    the ``rerun.notebook.Viewer`` (display it: the last expression of a cell) with the
    ``Explorer`` as its ``explorer`` attribute."""
    from ..errors import install_hint
    from .recording import APP_ID, _rr, recording_id

    try:
        from rerun.notebook import Viewer
    except ImportError:
        raise NonschwError(f"explore_widget needs rerun's notebook widget: {install_hint('explore')}") from None
    rr, _ = _rr()
    explorer = Explorer(ds, threads=threads)
    rec = rr.RecordingStream(APP_ID, recording_id=recording_id(ds), make_default=False, make_thread_default=False)
    viewer = Viewer(recording=rec, width=width, height=height)

    def show(fresh=(), status=""):
        explorer.log(rec, fresh, status)
        rec.flush()

    def on_event(event):
        cell = selected_cell(ds, event)
        if cell is not None:
            explorer.select(cell, show)

    viewer.on_event(on_event)
    show(status="select a cell of the map to integrate its orbit")
    viewer.explorer = explorer
    return viewer


def cells_markdown(ds: Dataset, orbits: list[CellOrbit]) -> str:
    """The explored cells as tables: where each lies, its value again and in the journal (and
    its sup-FLI), whether they are equal bit for bit; then each cell's whole starting point."""
    shown = ds.shows.name
    sup = "sup_fli" if shown == "fli" else None
    lines = [f"# Explored cells of {ds.name}", "",
             f"| cell | where | {shown} again | {shown} in the journal | " + ("sup-FLI | " if sup else "")
             + "bit for bit | crossings |", "|---|---|---|---|---|" + ("---|" if sup else "") + "---|"]
    for o in orbits:
        again, stored = o.outputs.get(shown, math.nan), o.stored.get(shown)
        same = "n/a (a refined map's filled cell)" if o.same is None else ("yes" if o.same else "**no**")
        lines.append(f"| {o.cell} | {cell_label(ds, o)} | {again:.10g} | "
                     f"{'-' if stored is None else f'{stored:.10g}'} | "
                     + (f"{o.outputs.get(sup, math.nan):.6g} | " if sup else "") + f"{same} | {o.section['w'].size} |")
    if orbits:
        names = ds.system.axis_names
        lines += ["", "| cell | " + " | ".join(names) + " |", "|---|" + "---|" * len(names)]
        lines += [f"| {o.cell} | " + " | ".join(f"{float(ds.arrays[k][o.cell]):.10g}" for k in names) + " |"
                  for o in orbits]
    return "\n".join(lines)
