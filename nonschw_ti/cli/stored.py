"""The commands on stored runs: ``export``, ``export-rrd`` and ``view``, each parser beside its command."""
from __future__ import annotations

import os
import pathlib
import shutil
import subprocess
import sys

from ..errors import NonschwError
from ..files import check_output, is_our_recording, is_recording, stored_recording_id
from .common import cells as cell_index
from .common import count


def export_parser(sub) -> None:
    p = sub.add_parser("export", help="write a stored run as netCDF, Zarr (for xarray) or a rerun recording")
    p.add_argument("journal", metavar="RUN.mcap", help="a stored run (a finalised journal)")
    from ..products.export import FORMATS

    p.add_argument("--format", choices=tuple(FORMATS), default=None,
                   help="netcdf: a netCDF-4 file; zarr: a Zarr store (a folder); rrd: the rerun recording "
                        "(default: from the suffix of --out, .nc, .zarr or .rrd)")
    p.add_argument("--out", default=None, metavar="PATH",
                   help="the file or store to write (default: beside the .mcap, with the format's suffix)")
    p.add_argument("--overwrite", action="store_true",
                   help="replace a file, or a Zarr store, that nonschw-ti did not write")
    p.set_defaults(func=cmd_export)


def cmd_export(args) -> int:
    from ..products import export

    path = export.export_journal(args.journal, args.format, args.out, overwrite=args.overwrite)
    print(path)
    return 0


def _pair(text: str) -> tuple[float, float]:
    """'A,B' as two finite numbers (argparse type of --range and --size; ``common.numbers``)."""
    import argparse

    from .common import numbers

    try:
        pair = numbers(text)
    except argparse.ArgumentTypeError:
        pair = ()
    if len(pair) != 2:
        raise argparse.ArgumentTypeError(f"{text!r} must read A,B (two finite numbers)")
    return pair


def plot_parser(sub) -> None:
    from .common import add_style

    p = sub.add_parser("plot", help="draw a stored run's figure again: any output of a map, and its title, "
                                    "colours, range and size")
    p.add_argument("journal", metavar="RUN.mcap", help="a stored run (a finalised journal)")
    p.add_argument("--output", default=None, metavar="NAME",
                   help="the per-orbit output a map or 1-D scan shows: fli, sup_fli, lyapunov, megno, sali, "
                        "gali_2, ... (those the journal holds; default: the one it is read by)")
    p.add_argument("--title", default=None, metavar="TEXT", help="the figure's title (default: the run's own)")
    p.add_argument("--cmap", default=None, metavar="NAME", help="a matplotlib colour map for a map's colours "
                   "(default: the reading's diverging scale, viridis for another output)")
    p.add_argument("--range", type=_pair, default=None, metavar="LO,HI", dest="value_range",
                   help="the values the colours span (a map) or the value axis (a 1-D scan)")
    p.add_argument("--size", type=_pair, default=None, metavar="W,H", help="the figure's size in inches")
    add_style(p)
    p.add_argument("--out", default=None, metavar="FILE",
                   help="the .png or .pdf to write (default: beside the .mcap, NAME.png, or NAME_OUTPUT.png "
                        "with --output)")
    p.add_argument("--overwrite", action="store_true", help="replace a file that nonschw-ti did not write")
    p.set_defaults(func=cmd_plot)


def cmd_plot(args) -> int:
    from ..products import plots
    from ..scan import read_dataset

    journal = pathlib.Path(args.journal)
    if journal.suffix != ".mcap":
        raise NonschwError(f"{journal}: not a journal (.mcap); plot draws a stored run")
    out = args.out or journal.with_name(journal.stem + (f"_{args.output}" if args.output else "") + ".png")
    plots.check_figure_path(out, overwrite=args.overwrite)  # (before the journal is read)
    ds = read_dataset(journal, tolerate_truncation=False)
    path = plots.plot_journal(ds, out, output=args.output, title=args.title, cmap=args.cmap,
                              value_range=args.value_range, size=args.size, style=args.style,
                              overwrite=args.overwrite)
    print(path)
    return 0


def export_rrd_parser(sub) -> None:
    p = sub.add_parser("export-rrd", help="write the rerun recording (.rrd) of a stored run (= export --format rrd)")
    p.add_argument("run", metavar="RUN.mcap", help="a stored run (a finalised journal)")
    p.add_argument("--out", default=None, metavar="FILE.rrd",
                   help="the recording to write (default: beside the .mcap, with the same name)")
    p.add_argument("--overwrite", action="store_true", help="replace a file that nonschw-ti did not write")
    p.set_defaults(func=cmd_export_rrd)


def cmd_export_rrd(args) -> int:  # the older name of export --format rrd
    from ..products import export

    path = export.export_journal(args.run, "rrd", args.out, overwrite=args.overwrite)
    print(path)
    return 0


def _whole(rrd: pathlib.Path) -> pathlib.Path:
    """``rrd`` if it reads to its end, else one line (a cut recording is not handed out)."""
    from ..products import recording

    problem = recording.unreadable(rrd)
    if problem:
        raise NonschwError(f"{rrd}: the recording {problem} (cut short?); make it again from its journal with "
                           f"nonschw-ti export JOURNAL --format rrd --overwrite")
    return rrd


def _view_targets(run: pathlib.Path) -> list[pathlib.Path]:
    """The recordings to open for a run folder, a journal (its recording, made if missing or
    stale, after the journal is checked) or a recording (checked to be one)."""
    from ..products import recording
    from ..scan import read_dataset

    if run.is_dir():
        found = sorted(run.glob("*.rrd"))
        if not found:
            raise NonschwError(f"{run} holds no .rrd recordings (run a scan or export-rrd first)")
        bad = [str(f) for f in found if not is_recording(f)]
        if bad:
            raise NonschwError(f"{bad[0]} is not a rerun recording")
        for f in found:
            _whole(f)
        return found
    if run.suffix == ".mcap":
        ds = read_dataset(run, tolerate_truncation=False)  # a damaged or lying journal is refused
        rrd = run.with_suffix(".rrd")
        if stored_recording_id(rrd) == recording.recording_id(ds) and not recording.unreadable(rrd):
            return [rrd]  # (its id names the data it shows; and it reads whole)
        if rrd.exists() and not is_our_recording(rrd):
            raise NonschwError(f"{rrd} exists and was not written by nonschw-ti; move it away, or make the recording "
                               f"elsewhere with: nonschw-ti export {run} --format rrd --out OTHER.rrd")
        check_output(rrd, inputs=[run], ours=is_our_recording, what="its recording")
        return [recording.build_recording(ds, rrd)]
    if run.suffix == ".rrd" and run.is_file():
        if not is_recording(run):
            raise NonschwError(f"{run} is not a rerun recording")
        return [_whole(run)]
    raise NonschwError(f"{run}: not a run folder, .mcap or .rrd file")


def view_parser(sub) -> None:
    p = sub.add_parser("view", help="open a run in the rerun viewer, serve it to a browser (--web) or print the command")
    p.add_argument("run", metavar="RUN",
                   help="a run folder (every .rrd in it), a .mcap (the .rrd beside it, exported first if there is "
                        "none) or a .rrd")
    p.add_argument("--print-only", action="store_true", help="only print the viewer command")
    p.add_argument("--web", action="store_true",
                   help="serve rerun's web viewer (no screen needed) and print the address to open; Ctrl-C stops "
                        "it (exit code 130)")
    p.add_argument("--port", type=int, default=9090, metavar="N",
                   help="with --web: the port of the page and its recordings (default 9090)")
    p.add_argument("--bind", default="127.0.0.1", metavar="ADDR",
                   help="with --web: the address the page and its recordings are served on, 0.0.0.0 for every interface "
                        "(default 127.0.0.1)")
    p.set_defaults(func=cmd_view)


def cmd_view(args) -> int:
    from ..products.viewer import WebViewer
    from ..products.web import stopped_by_signals

    targets = _view_targets(pathlib.Path(args.run))
    if args.web:
        viewer = WebViewer(targets, port=args.port, bind=args.bind)
        try:
            with stopped_by_signals(), viewer:
                print(f"serving {', '.join(map(str, targets))} in rerun's web viewer (Ctrl-C stops it); open",
                      flush=True)
                print(f"  {viewer.url}", flush=True)
                print(viewer.remote_hint(), flush=True)
                code = viewer.wait()
        except KeyboardInterrupt:
            print("nonschw-ti view: interrupted; the web viewer is stopped", file=sys.stderr)
            return 130
        raise NonschwError(f"rerun's web viewer stopped by itself (exit code {code})")
    viewer = shutil.which("rerun")
    command = [viewer or "rerun", *map(str, targets)]
    has_screen = bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")) or sys.platform == "darwin"
    if viewer and has_screen and not args.print_only:
        subprocess.Popen(command, start_new_session=True)
        print(f"opened the rerun viewer on {', '.join(map(str, targets))}")
    else:  # (the program by its name, as one types it: the full path of a venv says nothing useful)
        print("no screen here to open the viewer on; open the recording with:")
        print("  " + " ".join(["rerun", *map(str, targets)]))
    return 0


def _axis_values(text: str, axes) -> list[float]:
    """``--at``'s values, one finite number per axis inside that axis (to half a cell beyond its
    ends): the nearest cell of a value far off the map, or of nan, would be an edge cell or cell 0."""
    import math

    try:
        values = [float(v) for v in text.split(",")]
    except ValueError:
        raise NonschwError(f"--at {text!r}: give the axis values as numbers, V or V,V") from None
    if len(values) != len(axes):
        raise NonschwError(f"--at {text!r}: give one value per axis ({', '.join(a['name'] for a in axes)})")
    for value, axis in zip(values, axes):
        points = [float(v) for v in axis["values"]]
        lo, hi = min(points), max(points)
        half = (hi - lo) / (2 * (len(points) - 1)) if len(points) > 1 else 1e-9 * max(1.0, abs(lo))
        if not math.isfinite(value):
            raise NonschwError(f"--at {text!r}: {axis['name']} = {value!r} is not a finite number")
        if not lo - half <= value <= hi + half:
            raise NonschwError(f"--at {text!r}: {axis['name']} = {value:g} is outside the map's {axis['name']} "
                               f"axis, {lo:g} .. {hi:g}")
    return values


def explore_parser(sub) -> None:
    p = sub.add_parser("explore", help="integrate cells of a stored map again (bit for bit) and write their sections "
                                       "and indicator histories beside the map")
    p.add_argument("journal", metavar="RUN.mcap", help="a stored FLI, SALI or GALI map or 1-D scan")
    p.add_argument("--cell", type=cell_index, action="append", default=[], metavar="N",
                   help="a cell by its flat index (C order over the axes); repeat for more")
    p.add_argument("--at", action="append", default=[], metavar="V[,V]",
                   help="the cell nearest to these axis values (one per axis); repeat for more")
    p.add_argument("--out", default=None, metavar="FILE.rrd",
                   help="the recording to write (default: NAME-explore.rrd beside the journal)")
    p.add_argument("--overwrite", action="store_true", help="replace a file that nonschw-ti did not write")
    p.add_argument("--threads", type=count, default=None, metavar="N", help="CPU threads (default: all cores)")
    p.add_argument("--web", action="store_true",
                   help="serve the map in rerun's web viewer and integrate each cell selected there; prints the "
                        "address to open; Ctrl-C stops it (exit code 130); needs the 'explore' extra")
    p.add_argument("--port", type=int, default=9090, metavar="N", help="with --web: the page's port (default 9090)")
    p.add_argument("--bind", default="127.0.0.1", metavar="ADDR",
                   help="with --web: the address to listen on, 0.0.0.0 for every interface (default 127.0.0.1)")
    p.set_defaults(func=cmd_explore)


def cmd_explore(args) -> int:
    from ..products.explore import Explorer, describe
    from ..scan.dataset import read_dataset

    journal = pathlib.Path(args.journal)
    out = pathlib.Path(args.out) if args.out else journal.with_name(f"{journal.stem}-explore.rrd")
    check_output(out, inputs=[journal], overwrite=args.overwrite, ours=is_our_recording)
    explorer = Explorer(read_dataset(journal, tolerate_truncation=False), threads=args.threads)
    cells = list(args.cell)
    for text in args.at:
        cells.append(explorer.cell_at(*_axis_values(text, explorer.ds.axes)))
    if args.web:
        from ..products.explore_web import serve_explorer
        from ..products.viewer import resolve_bind

        if not 1 <= args.port <= 65535:
            raise NonschwError(f"--port {args.port} must be in 1..65535")
        for cell in dict.fromkeys(cells):  # (named cells are integrated before the page opens)
            explorer.orbit(cell)
        return serve_explorer(explorer, port=args.port, bind=resolve_bind(args.bind))
    if not cells:
        raise NonschwError("give the cells to explore: --cell N or --at V[,V] (repeatable), or --web")
    differ = 0
    for cell in dict.fromkeys(cells):
        o = explorer.orbit(cell)
        differ += o.same is False
        print(f"{describe(explorer.ds, o)}; {o.section['w'].size} crossings; {o.wall_s:.2f} s")
    print(explorer.write(out))
    return 1 if differ else 0
