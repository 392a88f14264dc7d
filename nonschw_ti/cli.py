"""Command line: a thin layer over the Python API.

Bad input exits with code 2 and one line naming the bad value (no traceback).
"""
from __future__ import annotations

import argparse
import contextlib
import dataclasses
import json
import logging
import math
import os
import pathlib
import re
import shutil
import signal
import subprocess
import sys
import threading

from ._version import __version__
from .engine import runtime
from .engine.runtime import BUILD_LOG
from .errors import NonschwError
from .files import check_folder, check_output, is_our_recording, is_recording, stored_recording_id
from .indicators import METHODS, REGISTRY, declared_outputs
from .integrators.schemes import SCHEMES
from .system import PARAM_NAMES, Params, Status, require_allowed

#: What a command needs beyond parsing is imported when it runs (a fresh ``orbit`` does not
#: import the scans, the products or the benchmarks): ``from .x import y`` inside each command.

#: --lanes help: the default comes from the runtime (halved for batches with fewer orbits per thread).
LANES_HELP = (f"orbits per CPU thread, carried as SIMD lanes (default {runtime.DEFAULT_LANES}, 4 for sali, gali and "
              "spectrum, fewer when a thread has fewer orbits; results do not depend on it)")


def _finite(text: str) -> float:
    """A finite number (nan and inf are refused where any number is read)."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"invalid number: {text!r}") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"{text!r} is not a finite number")
    return value


def _count(text: str) -> int:
    """A whole number >= 1 (threads, samples, capacity, tile size, steps, workers)."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"invalid whole number: {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"{value} must be >= 1")
    return value


def _polar_angle(text: str) -> float:
    """theta0 in (0, pi): the coordinates fail on the axis."""
    value = _finite(text)
    if not 0.0 < value < math.pi:
        raise argparse.ArgumentTypeError(f"{text!r} must lie in (0, pi)")
    return value


#: What argparse must read as a negative number, not an option: -8e-4, -.5, -1E+3, -inf (its own
#: pattern knows only -8 and -0.5, so ``--Q -8e-4`` read -8e-4 as an unknown option).
NEGATIVE_NUMBER = re.compile(r"^-(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?$|^-(inf|infinity|nan)$", re.IGNORECASE)


class _Parser(argparse.ArgumentParser):
    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self._negative_number_matcher = NEGATIVE_NUMBER  # (argparse's hook for this; no option looks like one)

    def error(self, message: str):  # one line, exit 2
        self.exit(2, f"{self.prog}: error: {message}\n")


def _add_params(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("parameters (defaults: Fig. 1 of Zhang et al. 2022)")
    defaults = Params()
    for name in PARAM_NAMES:
        g.add_argument(f"--{name}", type=_finite, default=getattr(defaults, name), metavar="X",
                       help=f"(default {getattr(defaults, name):g})")


def _add_integrator(p: argparse.ArgumentParser, *, step: float, until: float) -> None:
    g = p.add_argument_group("integrator")
    g.add_argument("--scheme", default="S4", help=f"composition scheme: {', '.join(SCHEMES)} (default S4)")
    g.add_argument("--step", type=_finite, default=step, help=f"step sigma in w (default {step:g})")
    g.add_argument("--until", type=_finite, default=None, help=f"integrate to this w (default {until:g})")
    g.add_argument("--until-tau", type=_finite, default=None,
                   help="instead: integrate until the proper time reaches this (natural for --alpha != 0)")
    g.add_argument("--alpha", type=_finite, default=0.0,
                   help="Sundman-type transformation d tau = (1+h) r^alpha dw (default 0: the paper's)")
    g.set_defaults(default_until=until)
    g.add_argument("--fused", action="store_true", help="fuse D..G into one flow (faster, same map to rounding)")
    g.add_argument("--arch", default="cpu", help="Taichi backend: cpu (default) or cuda")
    g.add_argument("--threads", type=_count, default=None, help="CPU threads (default: all cores)")
    g.add_argument("--lanes", type=int, default=None, choices=(1, 2, 4, 8),
                   help=LANES_HELP)


def _params_from(args) -> Params:
    return Params(**{name: getattr(args, name) for name in PARAM_NAMES})


def _span(args) -> dict:
    """until / until_tau for the API: exactly one (the command's default until if neither)."""
    if args.until is not None and args.until_tau is not None:
        raise NonschwError("give either --until (in w) or --until-tau (in proper time), not both")
    if args.until_tau is not None:
        return {"until_tau": args.until_tau, "alpha": args.alpha}
    return {"until": args.default_until if args.until is None else args.until, "alpha": args.alpha}


class _LazyBar:
    """A tqdm bar on stderr, made at the first progress report: after the kernel's build line."""

    def __init__(self, desc: str):
        self.desc, self.bar = desc, None

    def update(self, done: int, total: int) -> None:
        if self.bar is None:
            from tqdm import tqdm

            self.bar = tqdm(total=0, unit="step", unit_scale=True, desc=self.desc, disable=None, leave=False,
                            file=sys.stderr)
        self.bar.total = total
        self.bar.n = done
        self.bar.refresh()

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


def _progress_bar(total_hint: str):
    bar = _LazyBar(total_hint)
    return bar, bar.update


class _BuildLine(logging.Handler):
    """One line on stderr per kernel built: what it computes, then (on the same line) how long
    building it took: ``nonschw-ti scan: building kernel (two-particle FLI, S4, 8 lanes) ... 1.2 s``."""

    def __init__(self, command: str):
        super().__init__(logging.INFO)
        self.command = command

    def emit(self, record: logging.LogRecord) -> None:
        phase = getattr(record, "phase", None)
        if phase == "start":
            sys.stderr.write(f"nonschw-ti {self.command}: building kernel ({record.kernel}) ... ")
        elif phase == "done":
            sys.stderr.write(f"{record.seconds:.1f} s\n")
        sys.stderr.flush()


@contextlib.contextmanager
def _build_lines(args):
    """Say on stderr which kernels are built and how long that took (not with --json)."""
    if getattr(args, "json", False):
        yield
        return
    handler = _BuildLine(args.command)
    level, BUILD_LOG.level = BUILD_LOG.level, logging.INFO
    BUILD_LOG.addHandler(handler)
    try:
        yield
    finally:
        BUILD_LOG.removeHandler(handler)
        BUILD_LOG.setLevel(level)


def cmd_orbit(args) -> int:
    from .api import integrate

    params = _params_from(args)
    require_allowed(params, args.r0, theta0=args.theta0, pr0=args.pr0)
    bar, update = _progress_bar("orbit")
    try:
        res = integrate(params, r0=args.r0, theta0=args.theta0, pr0=args.pr0, scheme=args.scheme,
                        step=args.step, samples=args.samples, fused=args.fused,
                        escape_radius=args.escape_radius, arch=args.arch, threads=args.threads,
                        progress=update, **_span(args))
    finally:
        bar.close()
    out = res.summary(0)
    if args.samples is not None:
        m = int(res.history_count[0])
        out["samples"] = {k: [_json_float(x) for x in v[0, :m]] for k, v in res.history.items()
                          if k not in ("fli", "megno")}  # (no indicator runs here)
    if args.json:
        print(json.dumps(out))
        return 0
    f = out["final"]
    print(f"orbit r0 = {args.r0:g}  ({res.scheme}{' fused' if res.fused else ''}, step {args.step:g}, "
          f"alpha {args.alpha:g}, {res.arch} x {res.threads} threads)")
    print(f"  status   {out['status']} after {out['steps']} steps, w = {out['w']:g}, tau = {f['tau']:.10g}")
    print(f"  |H+1/2|  max {out['max_dJ']:.3e}, final {out['final_dJ']:.3e}")
    print(f"  final    r = {f['r']:.10g}, theta = {f['theta']:.10g}, p_r = {f['p_r']:.10g}, "
          f"p_theta = {f['p_theta']:.10g}")
    print(f"  wall     {out['wall_s']:.3f} s ({out['steps'] / max(out['wall_s'], 1e-9):.3e} steps/s)")
    return 0


def _json_float(x) -> float | None:
    x = float(x)
    return None if math.isnan(x) else x


def _require_start(params: Params, args, r0: float) -> None:
    require_allowed(params, r0, theta0=args.theta0, pr0=args.pr0)


def cmd_fli(args) -> int:
    from .api import fast_lyapunov_indicator
    from .indicators import carrier
    from .products import plots

    row = carrier(args.method)
    if args.plot and not row.has_fli:
        raise NonschwError(f"--plot draws the FLI curve; method {args.method!r} has no FLI")
    if args.plot and args.samples is None:  # (before any work)
        raise NonschwError("--plot needs --samples N (the FLI curve is drawn from the samples)")
    if args.plot:
        plots.check_figure_path(args.plot)
    params = _params_from(args)
    _require_start(params, args, args.r0)
    bar, update = _progress_bar("fli")
    try:
        span = _span(args)
        res = fast_lyapunov_indicator(params, args.r0, method=args.method, d0=args.d0, until=span.pop("until", None),
                                      step=args.step, scheme=args.scheme, theta0=args.theta0, pr0=args.pr0,
                                      samples=args.samples, fused=args.fused, arch=args.arch,
                                      threads=args.threads, progress=update, **span)
    finally:
        bar.close()
    if res.status[0] == Status.FORBIDDEN:
        raise NonschwError(f"r0 = {args.r0!r}: the two-particle neighbour at r0 + d0 = {args.r0 + args.d0!r} "
                           "is a forbidden start")
    out = {**{name: (_json_float(res.outputs[name][0]) if name in res.outputs else None)
              for name in declared_outputs()},  # (every declared output; null where this method has none)
           "status": res.status_labels[0], "steps": int(res.steps[0]), "wall_s": res.wall_s,
           "build_s": res.build_s}
    if args.samples is not None:
        m = int(res.history_count[0])
        shown = ("w", "fli", "megno") + tuple(o.name for o in row.history_outputs if o.name not in ("fli", "megno"))
        out["samples"] = {k: [_json_float(x) for x in res.history[k][0, :m]] for k in shown}
    reads = row.reads  # (the method's own reading, if any)
    threshold = args.threshold if args.threshold is not None or reads is None else reads.threshold
    if args.plot:
        plots.save_figure(plots.fli_curve_figure(res, threshold=threshold), args.plot)
    if args.json:
        print(json.dumps(out))
        return 0
    verdict = reads.read(res.outputs[reads.name], threshold)[0] if reads is not None else None
    print(f"{'FLI' if row.has_fli else row.name.upper()} ({args.method}, {res.scheme}, step {args.step:g}, "
          f"alpha {args.alpha:g}) of r0 = {args.r0:g} at w = {res.w[0]:g}, tau = {res.state[0, 4]:.6g}")
    if row.has_fli:
        print(f"  FLI      {out['fli'] if out['fli'] is None else format(out['fli'], '.4f')}  -> {verdict} "
              f"(threshold {threshold:g})")
        print(f"  lambda   {res.lyapunov[0]:.4e} per unit w")
        if res.megno is not None:
            print(f"  MEGNO    {res.megno[0]:.4f}  (2 for quasi-periodic orbits)")
    else:
        width = max(8, *(len(o.name) for o in row.outputs))
        for o in row.outputs:
            value = out[o.name]
            reading = (f"  -> {verdict} ({'at or below' if o.chaotic == 'below' else 'at or above'} {threshold:g} "
                       f"reads chaotic)") if o is reads else ""
            print(f"  {o.name:{width}} {'n/a' if value is None else format(value, '.4g')}{reading}   ({o.long_name})")
    print(f"  status   {out['status']} after {out['steps']} steps; wall {res.wall_s:.3f} s")
    return 0


def cmd_section(args) -> int:
    from .api import poincare_section
    from .indicators import POINT_COLS, Section
    from .products import plots

    params = _params_from(args)
    if len(args.r0) == 1:
        _require_start(params, args, args.r0[0])
    sec = Section(capacity=args.capacity, direction=-1 if args.downward else 1)
    if args.plot:
        plots.check_figure_path(args.plot)  # (before any work)
    bar, update = _progress_bar("section")
    try:
        span = _span(args)
        res = poincare_section(params, args.r0, section=sec, until=span.pop("until", None), step=args.step,
                               scheme=args.scheme, theta0=args.theta0, pr0=args.pr0, fused=args.fused,
                               arch=args.arch, threads=args.threads, progress=update, **span)
    finally:
        bar.close()
    pts = res.section
    orbits = []
    for i, r0 in enumerate(args.r0):
        row = {"r0": r0, "status": res.status_labels[i], "n_points": int(pts.count[i]),
               "overflow": int(pts.overflow[i])}
        if args.points:
            row["points"] = {k: v.tolist() for k, v in pts.points(i).items() if k in POINT_COLS[:5]}
        orbits.append(row)
    if args.plot:
        plots.save_figure(plots.section_figure(res, labels=[f"r0 = {r:g}" for r in args.r0]), args.plot)
    if args.json:
        print(json.dumps({"orbits": orbits, "steps": [int(s) for s in res.steps], "wall_s": res.wall_s,
                          "build_s": res.build_s}))
        return 0
    print(f"Poincare section theta = pi/2, {'downward' if args.downward else 'upward'} "
          f"({res.scheme}, step {args.step:g}, alpha {args.alpha:g})")
    print(f"  {'r0':>10} {'status':>10} {'points':>8} {'overflow':>9}")
    for row in orbits:
        print(f"  {row['r0']:10g} {row['status']:>10} {row['n_points']:8d} {row['overflow']:9d}")
    if args.plot:
        print(f"  plot written to {args.plot}")
    print(f"  wall {res.wall_s:.3f} s")
    return 0


def cmd_scan(args) -> int:
    from .products import workers as product_writers

    with product_writers.Writers() as writers:  # (first: it warms up while this process imports and builds)
        return _scan(args, writers)


def _scan(args, writers) -> int:
    from .integrators.sundman import alpha_problem
    from .products import reproduce
    from .scan import find_spec, load_spec, run_scan

    spec = load_spec(find_spec(args.spec), args.preset)
    if args.alpha is not None:
        if alpha_problem(args.alpha):
            raise NonschwError(f"--alpha {alpha_problem(args.alpha)}")
        spec = dataclasses.replace(spec, alpha=float(args.alpha))
    log = (lambda msg: print(f"nonschw-ti scan: {msg}", file=sys.stderr))
    if args.workers is not None and args.workers < 1:
        raise NonschwError(f"--workers {args.workers} must be >= 1")
    if args.scheduler and args.workers:
        raise NonschwError("give either --scheduler (an existing Dask cluster) or --workers (a local one), not both")
    plots_too = not args.no_plots
    if pathlib.Path(args.out).is_dir():  # products that could not be written are refused before the run
        reproduce.check_product_paths(args.out, spec.name, plots=plots_too)
    outcome = run_scan(spec, args.out, resume=args.resume, overwrite=args.overwrite, arch=args.arch,
                       threads=args.threads, tile_size=args.tile_size, show_progress=not args.json, log=log,
                       scheduler=args.scheduler, workers=args.workers)
    result = outcome.as_json()
    if outcome.complete or outcome.interrupted:
        result.update(writers.write(outcome.mcap, plots=plots_too))
    if args.json:
        print(json.dumps(result))
    else:
        if spec.refine is None:
            print(f"{spec.name}: {outcome.orbits} orbits -> {outcome.mcap}")
        else:
            print(f"{spec.name}: {outcome.orbits} cells, {outcome.orbits_computed} orbits computed "
                  f"({100.0 * outcome.orbits_computed / outcome.orbits:.1f} %, start grid "
                  f"{' x '.join(map(str, spec.refine.start))} and {spec.refine.levels} levels) -> {outcome.mcap}")
        print(f"  rerun    {result['rrd']}" + (f"   plots {', '.join(result['figures'])}" if "figures" in result else ""))
        print(f"  status   {', '.join(f'{k} {v}' for k, v in outcome.status_counts.items())}")
        for tr in outcome.transitions:
            print(f"  {tr['axis']} in [{tr['between'][0]:.6g}, {tr['between'][1]:.6g}]: -> {tr['to']}")
        if outcome.tiles_recovered:
            print(f"  resumed: {outcome.tiles_recovered} tiles recovered from the journal, {outcome.tiles_run} run")
        print(f"  wall     {outcome.wall_s:.2f} s")
    if outcome.interrupted:
        print(f"nonschw-ti scan: interrupted; {outcome.mcap} holds the finished tiles; "
              f"continue with --resume", file=sys.stderr)
        return 130
    return 0


def cmd_export(args) -> int:
    from .products import export

    path = export.export_journal(args.journal, args.format, args.out, overwrite=args.overwrite)
    print(path)
    return 0


def cmd_export_rrd(args) -> int:  # the older name of export --format rrd
    from .products import export

    path = export.export_journal(args.run, "rrd", args.out, overwrite=args.overwrite)
    print(path)
    return 0


def _whole(rrd: pathlib.Path) -> pathlib.Path:
    """``rrd`` if it reads to its end, else one line (a cut recording is not handed out)."""
    from .products import recording

    problem = recording.unreadable(rrd)
    if problem:
        raise NonschwError(f"{rrd}: the recording {problem} (cut short?); make it again from its journal with "
                           f"nonschw-ti export JOURNAL --format rrd --overwrite")
    return rrd


def _view_targets(run: pathlib.Path) -> list[pathlib.Path]:
    """The recordings to open for a run folder, a journal (its recording, made if missing or
    stale, after the journal is checked) or a recording (checked to be one)."""
    from .products import recording
    from .scan import read_dataset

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


def cmd_view(args) -> int:
    from .products import recording

    targets = _view_targets(pathlib.Path(args.run))
    if args.web:
        viewer = recording.WebViewer(targets, port=args.port, bind=args.bind)
        try:
            with viewer:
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
    else:
        print("no screen here to open the viewer on; open the recording with:")
        print("  " + " ".join(command))
    return 0


def cmd_claims(args) -> int:
    from .products import report

    log = (lambda msg: print(f"nonschw-ti claims: {msg}", file=sys.stderr))
    figures = [f.strip() for f in args.figures.split(",") if f.strip()] if args.figures is not None else None
    rep = report.build(args.preset, args.out, investigate_failures=args.investigate, threads=args.threads,
                       show_progress=not args.json, log=log, figures=figures)
    page = (report.write_page(rep["claims"], rep["datasets"], args.docs, statement_rows=rep["statements"],
                              investigations=rep["investigations"]) if args.docs else None)
    if args.json:
        print(json.dumps({**report.public(rep), "page": str(page) if page else None}))
        return 0
    for r in rep["claims"]:
        found = ", ".join(f"{a:.4g}..{b:.4g}" for a, b in zip(r["found"][::2], r["found"][1::2])) or "none"
        print(f"Fig. {r['figure']:4} {r['axis']} {r['side']} {r['paper_value']:g} -> {r['to']}: "
              f"{r['verdict']} (transitions near: {found})")
    for r in rep["investigations"]:
        print(f"  why Fig. {r['figure']}: {r['summary']}")
    for r in rep["statements"]:
        frac = ", ".join(f"{p['chaotic']}/{p['classified']}" for p in r["panels"])
        print(f"Fig. {r['figure']:5} {r['trend']} along {r['axis']}: {r['verdict']} (chaotic per panel: {frac})")
    if page:
        print(f"page written to {page}")
    return 0


def cmd_reproduce(args) -> int:
    from .products import reproduce

    log = (lambda msg: print(f"nonschw-ti reproduce: {msg}", file=sys.stderr))
    rows = reproduce.reproduce(args.figure, preset=args.preset, out_dir=args.out, arch=args.arch, threads=args.threads,
                     plots=not args.no_plots, show_progress=not args.json, log=log)
    print(json.dumps(rows) if args.json else reproduce.format_table(rows))
    return 0


def cmd_compare(args) -> int:
    from .products import compare

    if not (args.rtol >= 0.0):
        raise NonschwError(f"--rtol {args.rtol!r} must be >= 0")
    a, b, comparison = compare.compare_files(args.a, args.b, args.rtol, readings_differ=args.readings_differ)
    if args.json:
        print(json.dumps(dataclasses.asdict(comparison)))
    else:
        print(compare.format_comparison(a, b, comparison, args.rtol))
    return 0 if comparison.within_tolerance else 1


def cmd_bench(args) -> int:
    from . import bench, startup

    if args.atlas and not args.map:
        raise NonschwError("--atlas goes with --map")
    if args.map:
        if args.out is None:
            raise NonschwError("bench --map needs --out DIR (the maps' journals are kept there and reused)")
        from . import mapbench

        check_folder(args.out)
        result = mapbench.run_map_bench(args.out, atlas=args.atlas)
        print(json.dumps(result) if args.json else mapbench.format_map_bench(result))
        return 0
    if args.out is not None:
        raise NonschwError("--out goes with --map")
    if args.startup:
        result = startup.run_startup()
        print(json.dumps(result) if args.json else startup.format_startup(result))
        return 0
    if args.baseline is not None and not pathlib.Path(args.baseline).is_file():
        raise NonschwError(f"--baseline {args.baseline}: no such script")
    for flag, value in (("--peer-until", args.peer_until), ("--peer-chunk", args.peer_chunk)):
        if value is not None and not value > 0:
            raise NonschwError(f"{flag} {value!r} must be > 0")
    result = bench.run_bench(orbits=args.orbits, steps=args.steps, threads=args.threads, numpy_steps=args.numpy_steps,
                             extended=not args.quick, baseline=args.baseline, peer=args.peer,
                             peer_until=args.peer_until, peer_chunk=args.peer_chunk,
                             compile_times=True if args.compile else None)
    print(json.dumps(result) if args.json else bench.format_table(result))
    return 0


def _positive_int_list(text: str) -> list[int]:
    try:
        values = [int(v) for v in text.split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(f"invalid list of orbit counts: {text!r}") from None
    if not values or min(values) < 1:
        raise argparse.ArgumentTypeError(f"orbit counts must be >= 1: {text!r}")
    return values


def _add_start(p: argparse.ArgumentParser, several: bool = False) -> None:
    g = p.add_argument_group(f"start{'s' if several else ''} (theta0, p_r0 given; p_theta > 0 from H = -1/2)")
    if several:
        g.add_argument("--r0", type=_finite, nargs="+", default=[15.0, 50.0], help="initial radii (default 15 50)")
    else:
        g.add_argument("--r0", type=_finite, default=15.0, help="initial radius (default 15)")
    g.add_argument("--theta0", type=_polar_angle, default=math.pi / 2, help="initial polar angle (default pi/2)")
    g.add_argument("--pr0", type=_finite, default=0.0, help="initial radial momentum (default 0)")


def _orbit_parser(sub) -> None:
    p = sub.add_parser("orbit", help="integrate one orbit and report conservation and final state")
    _add_params(p)
    _add_start(p)
    _add_integrator(p, step=1.0, until=1e5)
    p.add_argument("--samples", type=_count, default=None, help="keep about N strided samples of the orbit")
    p.add_argument("--escape-radius", type=_finite, default=1e5, help="stop as escaped beyond this r (default 1e5)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=cmd_orbit)


def _fli_parser(sub) -> None:
    p = sub.add_parser("fli", help="fast Lyapunov indicator (and lambda, MEGNO) of one orbit")
    _add_params(p)
    _add_start(p)
    _add_integrator(p, step=4.0, until=2e6)
    p.add_argument("--method", choices=METHODS + tuple(a for m in METHODS for a in REGISTRY[m].aliases),
                   default="two-particle", metavar="{" + ",".join(METHODS) + "}",
                   help="; ".join(f"{m}: {REGISTRY[m].summary}" for m in METHODS) + " (default two-particle)")
    p.add_argument("--d0", type=_finite, default=1e-8, help="two-particle separation (default 1e-8)")
    p.add_argument("--threshold", type=_finite, default=None,
                   help="the reading's threshold (default the method's own: FLI >= 6, SALI <= 1e-8 read as chaotic)")
    p.add_argument("--samples", type=_count, default=None, help="keep about N samples of FLI(w)")
    p.add_argument("--plot", metavar="FILE", default=None, help="draw FLI against log10 w (PNG/PDF; needs --samples)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=cmd_fli)


def _section_parser(sub) -> None:
    p = sub.add_parser("section", help="Poincare section theta = pi/2 (p_theta > 0) of one or more orbits")
    _add_params(p)
    _add_start(p, several=True)
    _add_integrator(p, step=4.0, until=1e6)
    p.add_argument("--capacity", type=_count, default=4096, help="points kept per orbit (default 4096)")
    p.add_argument("--downward", action="store_true", help="crossings with p_theta < 0 instead")
    p.add_argument("--points", action="store_true", help="with --json: include the points")
    p.add_argument("--plot", metavar="FILE", default=None, help="draw r against p_r (PNG/PDF)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=cmd_section)


def _scan_parser(sub) -> None:
    p = sub.add_parser("scan", help="run a TOML scan spec (tiles journalled to DIR/NAME.mcap, resumable)")
    p.add_argument("spec", help="a spec file, or the name of a shipped spec (e.g. fig06a)")
    p.add_argument("--preset", default=None, help="apply the spec's [presets.NAME] overrides (e.g. quick)")
    p.add_argument("--out", default="runs", help="output folder (default ./runs)")
    p.add_argument("--resume", action="store_true", help="continue the journal DIR/NAME.mcap (after a crash or Ctrl-C)")
    p.add_argument("--overwrite", action="store_true", help="replace an existing DIR/NAME.mcap")
    p.add_argument("--arch", default="cpu", help="Taichi backend: cpu (default) or cuda")
    p.add_argument("--threads", type=_count, default=None,
                   help="CPU threads (default: all cores; with Dask: Taichi threads per worker, default 1)")
    p.add_argument("--lanes", type=int, default=None, choices=(1, 2, 4, 8),
                   help=LANES_HELP)
    p.add_argument("--tile-size", type=_count, default=None, help="orbits per tile (default: about 2e7 orbit-steps)")
    p.add_argument("--scheduler", metavar="tcp://HOST:PORT", default=None,
                   help="run the tiles on this Dask cluster (workers with one thread each)")
    p.add_argument("--workers", type=_count, default=None, help="start a local Dask cluster of N worker processes")
    p.add_argument("--alpha", type=_finite, default=None,
                   help="override the spec's integrator.alpha (d tau = (1+h) r^alpha dw)")
    p.add_argument("--no-plots", action="store_true", help="do not write DIR/NAME.png and .pdf")
    p.add_argument("--json", action="store_true", help="print one JSON object (no progress bar)")
    p.set_defaults(func=cmd_scan)


def _export_parser(sub) -> None:
    p = sub.add_parser("export", help="write a stored run as netCDF, Zarr (for xarray) or a rerun recording")
    p.add_argument("journal", help="a run's .mcap")
    from .products.export import FORMATS

    p.add_argument("--format", choices=tuple(FORMATS), default=None,
                   help="netcdf (.nc), zarr (.zarr folder) or rrd (default: from the --out suffix)")
    p.add_argument("--out", default=None, help="the file or store to write (default: beside the .mcap, "
                                               "with the format's suffix)")
    p.add_argument("--overwrite", action="store_true", help="replace a file (or Zarr store) not written by nonschw-ti")
    p.set_defaults(func=cmd_export)


def _export_rrd_parser(sub) -> None:
    p = sub.add_parser("export-rrd", help="write the rerun recording (.rrd) of a stored run (= export --format rrd)")
    p.add_argument("run", help="a run's .mcap")
    p.add_argument("--out", default=None, help="the .rrd to write (default: beside the .mcap)")
    p.add_argument("--overwrite", action="store_true", help="replace a file not written by nonschw-ti")
    p.set_defaults(func=cmd_export_rrd)


def _view_parser(sub) -> None:
    p = sub.add_parser("view", help="open a run in the rerun viewer, serve it to a browser (--web) or print the command")
    p.add_argument("run", help="a run folder, .mcap or .rrd")
    p.add_argument("--print-only", action="store_true", help="only print the viewer command")
    p.add_argument("--web", action="store_true",
                   help="serve rerun's web viewer (no screen needed) and print its URL; Ctrl-C stops it")
    p.add_argument("--port", type=int, default=9090,
                   help="with --web: the web page's port (default 9090); the recordings use the next port")
    p.add_argument("--bind", default="127.0.0.1",
                   help="with --web: the address to listen on (default 127.0.0.1; 0.0.0.0 for every interface)")
    p.set_defaults(func=cmd_view)


def _claims_parser(sub) -> None:
    p = sub.add_parser("claims", help="judge every caption claim of the paper on the shipped specs' scans")
    p.add_argument("--preset", choices=("quick", "full"), default="quick", help="quick (default) or full")
    p.add_argument("--out", default="runs", help="where the journals are (reused) or written (default ./runs)")
    p.add_argument("--docs", default="docs", help="write DOCS/reproduction.md and its figures ('' to skip)")
    p.add_argument("--threads", type=_count, default=None, help="CPU threads (default: all cores)")
    p.add_argument("--figures", default=None, metavar="LIST",
                   help="only these figures' claims and statements, comma-separated (e.g. 6a,8b,3; default: all)")
    p.add_argument("--investigate", action="store_true",
                   help="scan the window of every claim that does not reproduce again, one change at a time "
                        "(sigma/2, S6, alpha = 3/2, tangent FLI, w = 1e7, other r0, E, L)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=cmd_claims)


def _reproduce_parser(sub) -> None:
    p = sub.add_parser("reproduce", help="run the shipped paper-figure specs and write every figure")
    p.add_argument("figure", help="'all', a spec name (fig06a) or a prefix (fig06)")
    p.add_argument("--preset", choices=("quick", "full"), default="quick", help="quick (default) or full")
    p.add_argument("--out", default="figures", help="output folder (default ./figures)")
    p.add_argument("--arch", default="cpu", help="Taichi backend: cpu (default) or cuda")
    p.add_argument("--threads", type=_count, default=None, help="CPU threads (default: all cores)")
    p.add_argument("--no-plots", action="store_true", help="write MCAP and .rrd only")
    p.add_argument("--json", action="store_true", help="print the table as JSON")
    p.set_defaults(func=cmd_reproduce)


def _compare_parser(sub) -> None:
    p = sub.add_parser("compare", help="compare two stored scans; exit 1 when they differ beyond --rtol")
    p.add_argument("a", help="first .mcap")
    p.add_argument("b", help="second .mcap")
    p.add_argument("--rtol", type=_finite, default=0.0, help="relative tolerance (default 0: exact)")
    p.add_argument("--readings-differ", action="store_true",
                   help="compare FLI scans that read the FLI differently (final vs first passage of the threshold)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=cmd_compare)


def _bench_parser(sub) -> None:
    p = sub.add_parser("bench", help="orbit-steps per second of the kernels (literal, fused; 1 and all threads)")
    p.add_argument("--orbits", type=_positive_int_list, default=[2, 64, 4096], help="batch sizes (default 2,64,4096)")
    p.add_argument("--steps", type=_count, default=40000, help="S4 steps per orbit of the 64-orbit batch; other batches do the same orbit-steps")
    p.add_argument("--threads", type=_count, default=None, help="the 'all threads' count (default: all cores)")
    p.add_argument("--numpy-steps", type=_count, default=200, help="steps of the NumPy reference (default 200)")
    p.add_argument("--quick", action="store_true",
                   help="kernel rates only (skip the compile-time, accuracy, FLI-cost and scan tables)")
    p.add_argument("--baseline", metavar="SCRIPT", default=None,
                   help="also run a C baseline script printing one JSON line of one-thread rates")
    from .peer_heyoka import PEERS

    p.add_argument("--peer", choices=PEERS, default=None,
                   help="also run a peer integrator on the fig06a quick points (heyoka: the 'peer' extra)")
    p.add_argument("--peer-until", type=_finite, default=None, metavar="W",
                   help="end time in w of the peer comparison (default: the spec's 2e6; smaller for a quick look)")
    p.add_argument("--peer-chunk", type=_finite, default=None, metavar="DW",
                   help="w between the peer's distance checks and pull-backs (default 1000)")
    p.add_argument("--compile", action="store_true",
                   help="also with --quick: cold and warm compile time of each kernel variant (fresh processes)")
    p.add_argument("--startup", action="store_true",
                   help="only the cost of a fresh command: the quick specs, orbit and fli as new processes with an "
                        "empty and a warm kernel cache (wall, kernel build, work), and heyoka's fresh processes if installed")
    p.add_argument("--map", action="store_true",
                   help="only refinement: the dense and the refined 256^2 map_Q_k0 (fresh scans into --out, complete "
                        "journals reused), class agreement and orbit-steps")
    p.add_argument("--atlas", action="store_true", help="with --map: also the 1024^2 map_Q_k0 --preset atlas")
    p.add_argument("--out", default=None, help="with --map: the folder of the maps' journals")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=cmd_bench)


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="nonschw-ti", description=__doc__.splitlines()[0])
    parser.add_argument("--version", action="version", version=f"nonschw-ti {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    for add in (_orbit_parser, _fli_parser, _section_parser, _scan_parser, _export_parser, _export_rrd_parser,
                _view_parser, _reproduce_parser, _claims_parser, _compare_parser, _bench_parser):
        add(sub)
    return parser


def _os_fault(exc: OSError) -> str:
    """An operating system's refusal (disk full, file too large, permission, name too long, ...)
    in one line: what, and which file."""
    where = f"{exc.filename}: " if exc.filename else ""
    return f"{where}{exc.strerror or type(exc).__name__}" + (f" (errno {exc.errno})" if exc.errno else "")


def main(argv: list[str] | None = None) -> int:
    for stream in (sys.stdout, sys.stderr):  # a path the terminal's encoding cannot show is escaped, not a crash
        if hasattr(stream, "reconfigure"):
            stream.reconfigure(errors="backslashreplace")
    parser = build_parser()
    args = parser.parse_args(argv)
    if hasattr(signal, "SIGXFSZ") and threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # a file-size limit is then EFBIG, reported, not a kill
    try:
        runtime.choose_lanes(getattr(args, "lanes", None))  # (for this command only: reset below)
        with _build_lines(args):
            return int(args.func(args) or 0)
    except NonschwError as exc:
        print(f"nonschw-ti {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"nonschw-ti {args.command}: interrupted", file=sys.stderr)
        return 130
    except OSError as exc:  # the machine refused: one line (what was already complete is kept)
        if exc.errno is None:
            raise
        print(f"nonschw-ti {args.command}: error: {_os_fault(exc)}", file=sys.stderr)
        return 2
    except MemoryError:
        print(f"nonschw-ti {args.command}: error: out of memory", file=sys.stderr)
        return 2
    finally:
        runtime.choose_lanes(None)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
