"""rerun recordings (.rrd) of stored scans: maps, 1-D scans, sections replayed on a ``w``
timeline, Delta J / tau / FLI curves, a blueprint and the run's metadata.

Everything is logged with ``send_columns`` or as static data, so a recording holds no
wall-clock timeline and the same dataset always gives the same recording (``export_rrd`` of a
stored MCAP equals what ``scan`` wrote). Timelines: ``grid`` (index along a 1-D scan) and
``w`` (the paper's time, as an integer sequence: round(w)).
"""
from __future__ import annotations

import json
import pathlib

import numpy as np

from ..files import check_output, is_our_recording
from ..scan.dataset import Dataset, read_dataset
from .colors import fli_scale

APP_ID = "nonschw-ti"


def _rr():
    """rerun and its blueprint module, imported on first use (about 0.8 s)."""
    import rerun as rr
    import rerun.blueprint as rrb

    return rr, rrb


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
    return f"panel{int(d['panel'])}/r0_{d['r0']:g}"


def _log_map(rec, ds: Dataset):
    """Log a 2-D FLI map (``map/fli``, ``map/image`` on the scale of ``colors.fli_scale``,
    ``map/classification``, ``map/axes``) and return its view."""
    rr, rrb = _rr()
    thr, (a0, a1) = ds.threshold, ds.axes
    img = ds.grid("fli").T[::-1]  # (n0, n1) -> axis 0 along x, axis 1 along y (upwards)
    fin = img[np.isfinite(img)]
    scale = fli_scale(thr)  # the same scale as plots.map_plot
    rec.log("map/fli", rr.Tensor(img, dim_names=[f"{a1['name']} (down)", a0["name"]]), static=True)
    rec.log("map/image", rr.Image(scale.rgb(img)), static=True)
    chaotic = np.where(np.isnan(img), 0.5, (img >= thr).astype(np.float64))
    rec.log("map/classification", rr.Image((np.stack([chaotic, 0.2 + 0 * chaotic, 1 - chaotic], -1) * 255)
                                           .round().astype(np.uint8)), static=True)
    values = f"{fin.min():.3g} .. {fin.max():.3g}" if fin.size else "none"
    rec.log("map/axes", rr.TextDocument(
        f"x: {a0['name']} from {a0['values'][0]:g} to {a0['values'][-1]:g} ({len(a0['values'])})\n"
        f"y: {a1['name']} from {a1['values'][0]:g} (bottom) to {a1['values'][-1]:g} (top) ({len(a1['values'])})\n"
        f"FLI colour range {scale.description}; grey: orbit not ok; FLI values {values}\n"
        f"classification: red chaotic (FLI >= {thr:g}), blue regular"), static=True)
    return rrb.Vertical(rrb.Spatial2DView(origin="map", name="FLI map", contents=["map/image"]),
                        rrb.TextDocumentView(origin="map/axes", name="axes"), row_shares=[4, 1])


def build_recording(ds: Dataset, path) -> pathlib.Path:
    """Write the recording of ``ds`` to ``path`` (.rrd) and return the path."""
    rr, rrb = _rr()
    path = pathlib.Path(path)
    rec = rr.RecordingStream(APP_ID, recording_id=f"{ds.name}-{ds.meta['spec_digest'][:16]}",
                             make_default=False, make_thread_default=False)
    rec.save(str(path))
    views = []
    rec.log("meta", rr.TextDocument(metadata_markdown(ds), media_type=rr.MediaType.MARKDOWN), static=True)
    axes = ds.axes
    thr = ds.threshold
    if ds.kind == "fli" and len(axes) == 1:
        ax = axes[0]
        idx = np.arange(len(ax["values"]))
        cols = {"fli": ds.fli, "threshold": np.full(idx.size, thr), ax["name"]: np.asarray(ax["values"])}
        for name, values in cols.items():
            rec.send_columns(f"scan/{name}", indexes=[rr.TimeColumn("grid", sequence=idx)],
                             columns=rr.Scalars.columns(scalars=np.asarray(values, dtype=np.float64)))
        rec.log("scan/threshold", rr.SeriesLines(colors=[0, 0, 0], names="threshold"), static=True)
        rec.log("scan/fli", rr.SeriesPoints(colors=[200, 40, 40], names="FLI", marker_sizes=3.0), static=True)
        rec.log("scan/axis", rr.TextDocument(
            f"grid index i -> {ax['name']} = values[i], {ax['values'][0]:g} .. {ax['values'][-1]:g} "
            f"({len(ax['values'])} points); FLI >= {thr:g}: chaotic"), static=True)
        views.append(rrb.TimeSeriesView(origin="scan", name=f"FLI vs {ax['name']}",
                                        contents=["scan/fli", "scan/threshold"]))
    elif ds.kind == "fli" and len(axes) == 2:
        views.append(_log_map(rec, ds))
    if ds.sections:
        for o, pts in sorted(ds.sections.items()):
            if pts["r"].size == 0:
                continue
            rec.send_columns(f"sections/{_label(ds, o, ds.sections)}", indexes=[rr.TimeColumn("w", sequence=_sequence(pts["w"]))],
                             columns=rr.Points2D.columns(positions=np.stack([pts["r"], pts["p_r"]], axis=-1),
                                                         radii=np.full(pts["r"].size, -1.5)))
        every = rrb.VisibleTimeRange("w", start=rrb.TimeRangeBoundary.infinite(),
                                     end=rrb.TimeRangeBoundary.cursor_relative())
        views.append(rrb.Spatial2DView(origin="sections", name="sections (r, p_r)", time_ranges=[every]))
    if ds.samples:
        for o, smp in sorted(ds.samples.items()):
            label = _label(ds, o, ds.samples)
            seq = [rr.TimeColumn("w", sequence=_sequence(smp["w"]))]
            for name, key in (("dJ", "dJ"), ("tau", "tau"), ("fli", "fli")):
                values = np.asarray(smp[key], dtype=np.float64)
                if np.isfinite(values).any():
                    rec.send_columns(f"curves/{name}/{label}", indexes=seq, columns=rr.Scalars.columns(scalars=values))
        curve_views = [rrb.TimeSeriesView(origin=f"curves/{name}", name=title) for name, title in
                       (("dJ", "|H + 1/2| vs w"), ("tau", "tau vs w"), ("fli", "FLI vs w"))
                       if any(np.isfinite(np.asarray(s[name if name != "dJ" else "dJ"])).any()
                              for s in ds.samples.values())]
        views.append(rrb.Vertical(*curve_views))
    views.append(rrb.TextDocumentView(origin="meta", name="metadata"))
    rec.send_blueprint(rrb.Blueprint(rrb.Horizontal(*views), collapse_panels=True), make_active=True)
    rec.flush()
    rec.disconnect()
    return path


def export_rrd(mcap_path, rrd_path=None, *, overwrite: bool = False) -> pathlib.Path:
    """Make the .rrd of a stored run (default: beside it, same name). Refused (``OutputError``):
    onto the journal itself, over a file that is not one of our recordings (unless
    ``overwrite``; never over a journal), into a missing or read-only folder."""
    rrd_path = pathlib.Path(rrd_path) if rrd_path else pathlib.Path(mcap_path).with_suffix(".rrd")
    check_output(rrd_path, inputs=[mcap_path], overwrite=overwrite, ours=is_our_recording)
    ds = read_dataset(mcap_path, tolerate_truncation=False)
    return build_recording(ds, rrd_path)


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


def recording_fingerprint(path) -> str:
    """A stable JSON dump of ``read_recording`` (to compare two recordings)."""
    return json.dumps(read_recording(path), sort_keys=True, default=str)
