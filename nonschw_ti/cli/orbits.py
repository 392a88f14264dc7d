"""The commands on single orbits: ``orbit``, ``fli`` and ``section``, each parser beside its command."""
from __future__ import annotations

import json

from ..errors import NonschwError
from ..indicators import METHODS, REGISTRY, declared_outputs
from ..system import Status
from ..systems.deformed_schwarzschild import require_allowed
from ..system.contract import DEFAULT
from .common import (
    add_integrator,
    add_params,
    add_start,
    add_system,
    given,
    count,
    finite,
    json_float,
    params_from,
    progress_bar,
    require_start,
    run_span,
    system_start,
)


def orbit_parser(sub) -> None:
    p = sub.add_parser("orbit", help="integrate one orbit and report conservation and final state")
    add_params(p)
    add_start(p)
    add_integrator(p, step=1.0, until=1e5)
    p.add_argument("--samples", type=count, default=None, metavar="N",
                   help="keep about N evenly strided samples of the orbit (with --until-tau: one each time tau "
                        "passes a multiple of T/N)")
    p.add_argument("--escape-radius", type=finite, default=1e5, metavar="R",
                   help="stop the orbit as escaped once r exceeds R (default 1e5)")
    p.add_argument("--json", action="store_true", help="print one JSON object instead of the text report")
    p.set_defaults(func=cmd_orbit)


def cmd_orbit(args) -> int:
    from ..api import integrate

    params = params_from(args)
    require_allowed(params, args.r0, theta0=args.theta0, pr0=args.pr0)
    bar, update = progress_bar("orbit")
    try:
        res = integrate(params, r0=args.r0, theta0=args.theta0, pr0=args.pr0, scheme=args.scheme,
                        step=args.step, samples=args.samples, fused=args.fused,
                        escape_radius=args.escape_radius, arch=args.arch, threads=args.threads,
                        progress=update, **run_span(args))
    finally:
        bar.close()
    out = res.summary(0)
    if args.samples is not None:
        m = int(res.history_count[0])
        out["samples"] = {k: [json_float(x) for x in v[0, :m]] for k, v in res.history.items()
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


def fli_parser(sub) -> None:
    p = sub.add_parser("fli", help="fast Lyapunov indicator (and lambda, MEGNO) of one orbit")
    add_params(p)
    add_start(p)
    add_integrator(p, step=4.0, until=2e6)
    p.add_argument("--method", choices=METHODS + tuple(a for m in METHODS for a in REGISTRY[m].aliases),
                   default="two-particle", metavar="{" + ",".join(METHODS) + "}",
                   help="; ".join(f"{m}: {REGISTRY[m].summary}" for m in METHODS)
                        + " (see the methods table of the docs) (default two-particle)")
    p.add_argument("--d0", type=finite, default=1e-8, metavar="D",
                   help="the two-particle separation and pull-back distance, in (0, 0.1) (default 1e-8)")
    p.add_argument("--threshold", type=finite, default=None, metavar="X",
                   help="the reading's threshold: an FLI >= X, a SALI or GALI_2 <= X reads as chaotic "
                        "(default: the method's own, 6 for the FLI, 1e-8 for SALI and GALI_2)")
    p.add_argument("--samples", type=count, default=None, metavar="N",
                   help="keep about N samples of the history: FLI(w) and MEGNO, or the method's own columns")
    p.add_argument("--plot", metavar="FILE", default=None,
                   help="draw FLI against log10 w with the threshold, to a .png or .pdf file; needs --samples "
                        "(FLI methods only)")
    p.add_argument("--stop-at-threshold", action="store_true",
                   help="end the orbit once its reading reaches the threshold on the chaotic side (an FLI >= it; "
                        "a SALI, GALI_2 <= it); its steps and time then say when (a time-to-chaos reading)")
    p.add_argument("--json", action="store_true", help="print one JSON object instead of the text report")
    add_system(p)
    p.set_defaults(func=cmd_fli)


def cmd_fli(args) -> int:
    from ..api import fast_lyapunov_indicator
    from ..indicators import carrier
    from ..products import plots

    row = carrier(args.method)
    if args.plot and not row.has_fli:
        raise NonschwError(f"--plot draws the FLI curve; method {args.method!r} has no FLI")
    if args.plot and args.samples is None:  # (before any work)
        raise NonschwError("--plot needs --samples N (the FLI curve is drawn from the samples)")
    if args.plot:
        plots.check_figure_path(args.plot)
    reads = row.reads  # (the method's own reading, if any)
    _check_threshold(args, reads)
    threshold = args.threshold if args.threshold is not None or reads is None else reads.threshold
    if args.stop_at_threshold and reads is None:
        raise NonschwError(f"--stop-at-threshold: method {args.method!r} has no reading to stop at")
    stop = {"stop_at": threshold} if args.stop_at_threshold else {}
    if args.system != DEFAULT:
        return _fli_of_system(args, row, threshold, stop)
    params = params_from(args)
    require_start(params, args, args.r0)
    bar, update = progress_bar("fli")
    try:
        span = run_span(args)
        res = fast_lyapunov_indicator(params, args.r0, method=args.method, d0=args.d0, until=span.pop("until", None),
                                      step=args.step, scheme=args.scheme, theta0=args.theta0, pr0=args.pr0,
                                      samples=args.samples, fused=args.fused, arch=args.arch,
                                      threads=args.threads, progress=update, **span, **stop)
    finally:
        bar.close()
    if res.status[0] == Status.FORBIDDEN:
        raise NonschwError(f"r0 = {args.r0!r}: the two-particle neighbour at r0 + d0 = {args.r0 + args.d0!r} "
                           "is a forbidden start")
    out = {**{name: (json_float(res.outputs[name][0]) if name in res.outputs else None)
              for name in declared_outputs()},  # (every declared output; null where this method has none)
           "status": res.status_labels[0], "steps": int(res.steps[0]), "wall_s": res.wall_s,
           "build_s": res.build_s}
    if args.samples is not None:
        m = int(res.history_count[0])
        shown = ("w", "fli", "megno") + tuple(o.name for o in row.history_outputs if o.name not in ("fli", "megno"))
        out["samples"] = {k: [json_float(x) for x in res.history[k][0, :m]] for k in shown}
    if args.plot:  # (every command that writes a file says so)
        out["plot"] = str(plots.save_figure(plots.fli_curve_figure(res, threshold=threshold), args.plot))
        if not args.json:
            print(f"  plot written to {out['plot']}")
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


def _check_threshold(args, reads) -> None:
    """Refuse a --threshold that reads nothing: one for a method without a reading (the spectrum),
    or outside the range its output reads in (``api.threshold_problem``)."""
    from ..api import threshold_problem

    if args.threshold is None:
        return
    if reads is None:
        raise NonschwError(f"--threshold: method {args.method!r} has no reading (no output is read against a "
                           "threshold); leave --threshold out")
    problem = threshold_problem(reads, args.threshold)
    if problem:
        raise NonschwError(f"--threshold {problem}")


def _fli_of_system(args, row, threshold: float, stop: dict) -> int:
    """``fli --system NAME --state ...``: one orbit of another registered system."""
    from ..api import integrate, whole_steps
    from ..products import plots

    system, state, params = system_start(args)
    step = args.step if given(args, "step") else system.default_step  # (its own time scale)
    span = {"until_tau": args.until_tau} if args.until_tau is not None else {
        "until": system.default_span if args.until is None else args.until}
    if args.until is not None and args.until_tau is not None:
        raise NonschwError("give either --until or --until-tau (both are the system's time here), not both")
    bar, update = progress_bar("fli")
    try:
        res = integrate(params, system=system, state=state, step=step, scheme=args.scheme, fused=args.fused,
                        indicator=args.method, d0=args.d0, samples=args.samples, arch=args.arch,
                        threads=args.threads, progress=update, **span, **stop)
    finally:
        bar.close()
    n_steps = whole_steps(next(iter(span.values())), step)
    if res.status[0] == Status.FORBIDDEN:
        raise NonschwError(f"--state: the two-particle neighbour of this start (d0 = {args.d0:g}) cannot start")
    clock = system.state_names[4]
    out = {"system": system.name,
           **{name: (json_float(res.outputs[name][0]) if name in res.outputs else None) for name in row.output_names},
           "status": res.status_labels[0], "steps": int(res.steps[0]), clock: float(res.state[0, 4]),
           "stopped_at_threshold": bool(stop and int(res.steps[0]) < n_steps and int(res.status[0]) == Status.OK),
           "max_dJ": json_float(res.max_dJ[0]), "wall_s": res.wall_s, "build_s": res.build_s}
    if args.samples is not None:
        m = int(res.history_count[0])
        out["samples"] = {k: [json_float(x) for x in v[0, :m]] for k, v in res.history.items()
                          if k in ("w", "tau", "dJ") or k in row.output_names}
    if args.plot:  # (every command that writes a file says so)
        out["plot"] = str(plots.save_figure(plots.fli_curve_figure(res, threshold=threshold), args.plot))
        if not args.json:
            print(f"  plot written to {out['plot']}")
    if args.json:
        print(json.dumps(out))
        return 0
    reads = row.reads
    verdict = reads.read(res.outputs[reads.name], threshold)[0] if reads is not None else None
    print(f"{args.method} of {system.name} from {', '.join(f'{n} = {x:g}' for n, x in zip(system.state_names, args.state))} "
          f"({res.scheme}, step {step:g}) to {clock} = {out[clock]:.6g}")
    for o in row.outputs:
        value = out[o.name]
        reading = f"  -> {verdict} (threshold {threshold:g})" if reads is not None and o.name == reads.name else ""
        print(f"  {o.name:10} {'n/a' if value is None else format(value, '.4g')}{reading}   ({o.long_name})")
    ended = " (stopped at the threshold)" if out["stopped_at_threshold"] else ""
    print(f"  status     {out['status']} after {out['steps']} steps{ended}; |H - E| max {res.max_dJ[0]:.2e}; "
          f"wall {res.wall_s:.3f} s")
    return 0


def section_parser(sub) -> None:
    p = sub.add_parser("section", help="Poincare section theta = pi/2 (p_theta > 0) of one or more orbits")
    add_params(p)
    add_start(p, several=True)
    add_integrator(p, step=4.0, until=1e6)
    p.add_argument("--capacity", type=count, default=4096, metavar="N",
                   help="points kept per orbit; further crossings are counted as overflow (default 4096)")
    p.add_argument("--downward", action="store_true", help="collect the crossings with p_theta < 0 instead")
    p.add_argument("--points", action="store_true", help="with --json: include each orbit's points")
    p.add_argument("--plot", metavar="FILE", default=None,
                   help="draw r against p_r, one colour per orbit, to a .png or .pdf file")
    p.add_argument("--json", action="store_true", help="print one JSON object instead of the text report")
    p.set_defaults(func=cmd_section)


def cmd_section(args) -> int:
    from ..api import poincare_section
    from ..indicators import POINT_COLS, Section
    from ..products import plots

    params = params_from(args)
    if len(args.r0) == 1:
        require_start(params, args, args.r0[0])
    sec = Section(capacity=args.capacity, direction=-1 if args.downward else 1)
    if args.plot:
        plots.check_figure_path(args.plot)  # (before any work)
    bar, update = progress_bar("section")
    try:
        span = run_span(args)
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
    plot = None
    if args.plot:  # (every command that writes a file says so)
        plot = str(plots.save_figure(plots.section_figure(res, labels=[f"r0 = {r:g}" for r in args.r0]), args.plot))
    if args.json:
        print(json.dumps({"orbits": orbits, "steps": [int(s) for s in res.steps], "wall_s": res.wall_s,
                          "build_s": res.build_s, **({"plot": plot} if plot else {})}))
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
