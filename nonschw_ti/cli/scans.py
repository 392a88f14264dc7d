"""The commands that run, extend and compare scans: ``scan``, ``extend``, ``compare`` and ``agree``,
each parser beside its command."""
from __future__ import annotations

import dataclasses
import json
import pathlib
import sys

from ..errors import NonschwError
from .common import (
    add_style,
    LANES_HELP,
    count,
    finite,
)


def scan_parser(sub) -> None:
    p = sub.add_parser("scan", help="run a TOML scan spec (tiles journalled to DIR/NAME.mcap, resumable)")
    p.add_argument("spec", metavar="SPEC", help="a spec file, or the name of a shipped spec (e.g. fig06a)")
    p.add_argument("--preset", default=None, metavar="NAME",
                   help="apply the spec's [presets.NAME] overrides (every shipped spec has quick and full)")
    p.add_argument("--out", default="runs", metavar="DIR",
                   help="output folder: DIR/NAME.mcap, .rrd, .png and .pdf (default ./runs)")
    p.add_argument("--resume", action="store_true",
                   help="continue the journal DIR/NAME.mcap after a crash, a kill or Ctrl-C")
    p.add_argument("--overwrite", action="store_true", help="replace an existing DIR/NAME.mcap")
    p.add_argument("--alpha", type=finite, default=None, metavar="A",
                   help="replace the spec's integrator.alpha (A in [-4, 4]); part of the resolved spec "
                        "(default: the spec's)")
    p.add_argument("--estimate", action="store_true",
                   help="print what the scan will cost (orbits, orbit-steps, memory, and the time on this "
                        "machine from a short calibration run of some of its orbits) and run nothing")
    p.add_argument("--yes", action="store_true",
                   help="run a scan of more than 1e12 orbit-steps (about a day on 2 cores), which is refused "
                        "without it")
    _run_arguments(p, lanes=True)
    p.set_defaults(func=cmd_scan)


def _run_arguments(p, *, lanes: bool) -> None:
    """The options of a run of tiles (``scan``, ``extend``): where and how its tiles run, and its
    products."""
    p.add_argument("--arch", default="cpu", metavar="ARCH", help="Taichi backend: cpu or cuda (default cpu)")
    p.add_argument("--threads", type=count, default=None, metavar="N",
                   help="CPU threads; with Dask, the Taichi threads inside each task (default: all cores; "
                        "with Dask 1)")
    if lanes:
        p.add_argument("--lanes", type=int, default=None, choices=(1, 2, 4, 8), metavar="W",
                       help=LANES_HELP)
    p.add_argument("--tile-size", type=count, default=None, metavar="N",
                   help="orbits per tile; ignored by --resume, which keeps the journal's "
                        "(default: about 2e7 orbit-steps per thread)")
    p.add_argument("--scheduler", metavar="tcp://HOST:PORT", default=None,
                   help="run the tiles on this Dask cluster (workers with one thread each)")
    p.add_argument("--workers", type=count, default=None, metavar="N",
                   help="start a local Dask cluster of N single-threaded worker processes")
    p.add_argument("--no-plots", action="store_true", help="do not write DIR/NAME.png and DIR/NAME.pdf")
    add_style(p)
    p.add_argument("--json", action="store_true", help="print one JSON object (and no progress bar)")


def _check_options(args) -> None:
    """Refuse, before the spec is read or anything starts, options that contradict each other or
    exceed what this machine can run."""
    from ..resources import cores
    from ..scan.spec import MAX_ORBITS

    if args.resume and args.overwrite:
        raise NonschwError("give either --resume (continue the journal) or --overwrite (replace it), not both")
    if args.workers is not None and args.workers < 1:
        raise NonschwError(f"--workers {args.workers} must be >= 1")
    if args.scheduler and args.workers:
        raise NonschwError("give either --scheduler (an existing Dask cluster) or --workers (a local one), not both")
    if args.workers is not None and args.workers > cores():
        raise NonschwError(f"--workers {args.workers}: a local cluster here has at most {cores()} workers, one per "
                           f"core ({cores()} cores); for more, start a cluster and give --scheduler")
    if args.tile_size is not None and args.tile_size > MAX_ORBITS:
        raise NonschwError(f"--tile-size {args.tile_size}: a tile has at most {MAX_ORBITS} orbits (a scan's most)")


def cmd_scan(args) -> int:
    from ..products import workers as product_writers

    with product_writers.Writers() as writers:  # (first: it warms up while this process imports and builds)
        return _scan(args, writers)


def _scan(args, writers) -> int:
    from ..systems.deformed_schwarzschild.sundman import alpha_problem
    from ..products.writing import check_product_paths
    from ..scan import find_spec, load_spec, run_scan

    _check_options(args)
    spec = load_spec(find_spec(args.spec), args.preset)
    if args.alpha is not None:
        if alpha_problem(args.alpha):
            raise NonschwError(f"--alpha {alpha_problem(args.alpha)}")
        spec = dataclasses.replace(spec, alpha=float(args.alpha))
    log = (lambda msg: print(f"nonschw-ti scan: {msg}", file=sys.stderr))
    if args.estimate or not args.yes:
        done = _cost(args, spec, log)
        if done:
            return 0
    plots_too = not args.no_plots
    if pathlib.Path(args.out).is_dir():  # products that could not be written are refused before the run
        check_product_paths(args.out, spec.name, plots=plots_too)
    outcome = run_scan(spec, args.out, resume=args.resume, overwrite=args.overwrite, arch=args.arch,
                       threads=args.threads, tile_size=args.tile_size, show_progress=not args.json, log=log,
                       scheduler=args.scheduler, workers=args.workers)
    return _report(args, spec, outcome, writers, plots_too, "scan")


def _cost(args, spec, log) -> bool:
    """With --estimate: print the cost and say the command is done (True). Else refuse a scan of
    more than ``estimate.UNASKED_ORBIT_STEPS`` without --yes, and name the size of a long one."""
    from ..scan import estimate

    if args.estimate:
        e = estimate.estimate(spec, threads=args.threads, arch=args.arch, lanes=args.lanes)
        print(json.dumps(e.as_json()) if args.json else estimate.estimate_line(spec, e))
        return True
    w = estimate.work(spec)
    if w.orbit_steps > estimate.UNASKED_ORBIT_STEPS:
        raise NonschwError(f"{estimate.work_line(spec, w)}: more than {estimate.UNASKED_ORBIT_STEPS:.0e} "
                           f"orbit-steps; --estimate says how long here, --yes runs it")
    if w.orbit_steps > 1e10:
        log(estimate.work_line(spec, w))
    return False


def _report(args, spec, outcome, writers, plots_too: bool, command: str) -> int:
    """The products of a finished (or interrupted) run and what it prints: one JSON object, or
    the journal, recording, plots, status counts and transitions; 130 when interrupted."""
    result = outcome.as_json()
    if outcome.complete or outcome.interrupted:
        result.update(writers.write(outcome.mcap, plots=plots_too, style=args.style))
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
        if outcome.unsettled is not None:
            u = outcome.unsettled
            print(f"  settled  {u['changed']} of {u['of']} orbits changed class from {u['between'][0]:g} to "
                  f"{u['between'][1]:g}{_share(u)}")
        if outcome.step_agreement is not None:
            a = outcome.step_agreement
            print(f"  sigma/2  {a['agree']} of {a['of']} twin orbits read the same class at step {a['step']:g}"
                  f"{_share(a)}")
        if outcome.tiles_recovered:
            print(f"  resumed: {outcome.tiles_recovered} tiles recovered from the journal, {outcome.tiles_run} run")
        print(f"  wall     {outcome.wall_s:.2f} s")
    if outcome.interrupted:
        print(f"nonschw-ti {command}: interrupted; {outcome.mcap} holds the finished tiles; "
              f"continue with --resume", file=sys.stderr)
        return 130
    return 0


def _share(d: dict) -> str:
    """': F % (95 % interval L-H %)' of a fraction with its Wilson interval; '' of none."""
    if not d["of"]:
        return ""
    return f": {100 * d['fraction']:.1f} % (95 % interval {100 * d['low']:.1f}-{100 * d['high']:.1f} %)"


def extend_parser(sub) -> None:
    p = sub.add_parser("extend", help="carry a finished map to a later time from its stored end states "
                                      "(bit-identical to a direct run)")
    p.add_argument("journal", metavar="RUN.mcap", help="a complete journal of a map (indicator.kind = \"fli\")")
    when = p.add_mutually_exclusive_group(required=True)
    when.add_argument("--until", type=finite, default=None, metavar="W",
                      help="the later end in w (for a map that ran to integrator.until)")
    when.add_argument("--until-tau", type=finite, default=None, metavar="TAU",
                      help="the later end in proper time (for a map that ran to integrator.until_tau)")
    p.add_argument("--out", default=None, metavar="DIR",
                   help="output folder: DIR/NAME.mcap, .rrd, .png and .pdf (default: beside the journal, "
                        "NAME-to-wW or NAME-to-tauTAU)")
    p.add_argument("--resume", action="store_true", help="continue an interrupted extend into the same DIR")
    p.add_argument("--overwrite", action="store_true", help="replace an existing DIR/NAME.mcap")
    _run_arguments(p, lanes=False)
    p.set_defaults(func=cmd_extend)


def cmd_extend(args) -> int:
    from ..products import workers as product_writers

    with product_writers.Writers() as writers:
        return _extend(args, writers)


def _extend(args, writers) -> int:
    from ..products.writing import check_product_paths
    from ..scan import journal
    from ..scan.extend import extend_scan, extended_spec
    from ..scan.spec_toml import spec_from_meta

    _check_options(args)
    source = pathlib.Path(args.journal)
    contents = journal.read_journal(source, tolerate_truncation=True)
    metas = [journal.message_arrays(m) for t, m, _ in contents.messages if t == "/scan/meta"]
    if not metas:
        raise NonschwError(f"{source}: holds no /scan/meta; not a scan journal")
    spec = extended_spec(spec_from_meta(metas[0]), args.until, args.until_tau)
    out = args.out
    if out is None:
        clock, value = ("w", args.until) if args.until is not None else ("tau", args.until_tau)
        out = str(source.parent / f"{source.stem}-to-{clock}{value:g}".replace("e+0", "e").replace("e+", "e"))
    log = (lambda msg: print(f"nonschw-ti extend: {msg}", file=sys.stderr))
    plots_too = not args.no_plots
    if pathlib.Path(out).is_dir():
        check_product_paths(out, spec.name, plots=plots_too)
    outcome = extend_scan(source, out, until=args.until, until_tau=args.until_tau, resume=args.resume,
                          overwrite=args.overwrite, arch=args.arch, threads=args.threads, tile_size=args.tile_size,
                          show_progress=not args.json, log=log, scheduler=args.scheduler, workers=args.workers)
    return _report(args, spec, outcome, writers, plots_too, "extend")


def agree_parser(sub) -> None:
    p = sub.add_parser("agree", help="where two maps of one grid read the same class (any two indicators)")
    p.add_argument("a", metavar="A.mcap", help="a stored map")
    p.add_argument("b", metavar="B.mcap", help="a map of the same grid, of any indicator with a reading")
    p.add_argument("--plot", default=None, metavar="FILE", help="draw the agreement map into FILE (.png or .pdf)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=cmd_agree)


def cmd_agree(args) -> int:
    from ..products import agreement, plots
    from ..scan import read_dataset

    if args.plot:
        plots.check_figure_path(args.plot)
    a, b = read_dataset(args.a, tolerate_truncation=False), read_dataset(args.b, tolerate_truncation=False)
    result = agreement.agreement(a, b)
    if args.plot:
        result["plot"] = str(plots.save_figure(agreement.agreement_figure(a, b, result), args.plot))
    if args.json:
        print(json.dumps(result))
    else:
        print(agreement.format_agreement(a, b, result))
        if args.plot:
            print(f"plot: {result['plot']}")
    return 0


def compare_parser(sub) -> None:
    p = sub.add_parser("compare", help="compare two stored scans; exit 1 when they differ beyond --rtol")
    p.add_argument("a", metavar="A.mcap", help="a stored scan")
    p.add_argument("b", metavar="B.mcap", help="a stored scan of the same grid (a refined and a dense map of it too)")
    p.add_argument("--rtol", type=finite, default=0.0, metavar="R", help="relative tolerance (default 0: exact)")
    p.add_argument("--readings-differ", action="store_true",
                   help="compare FLI scans that read the FLI differently (the final FLI against its first "
                        "passage with stop_at_threshold); without it they are refused")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=cmd_compare)


def cmd_compare(args) -> int:
    from ..products import compare

    if not (args.rtol >= 0.0):
        raise NonschwError(f"--rtol {args.rtol!r} must be >= 0")
    a, b, comparison = compare.compare_files(args.a, args.b, args.rtol, readings_differ=args.readings_differ)
    if args.json:
        print(json.dumps(dataclasses.asdict(comparison)))
    else:
        print(compare.format_comparison(a, b, comparison, args.rtol))
    return 0 if comparison.within_tolerance else 1
