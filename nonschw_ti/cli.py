"""Command line: a thin layer over the Python API.

Bad input exits with code 2 and one line naming the bad value (no traceback).
"""
from __future__ import annotations

import argparse
import json
import math
import sys

from . import __version__
from .errors import NonschwError
from .physics import PARAM_NAMES, Params, require_allowed
from .schemes import SCHEMES


class _Parser(argparse.ArgumentParser):
    def error(self, message: str):  # one line, exit 2
        self.exit(2, f"{self.prog}: error: {message}\n")


def _add_params(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("parameters (defaults: Fig. 1 of Zhang et al. 2022)")
    defaults = Params()
    for name in PARAM_NAMES:
        g.add_argument(f"--{name}", type=float, default=getattr(defaults, name), metavar="X",
                       help=f"(default {getattr(defaults, name):g})")


def _add_integrator(p: argparse.ArgumentParser, *, step: float, until: float) -> None:
    g = p.add_argument_group("integrator")
    g.add_argument("--scheme", default="S4", help=f"composition scheme: {', '.join(SCHEMES)} (default S4)")
    g.add_argument("--step", type=float, default=step, help=f"step sigma in w (default {step:g})")
    g.add_argument("--until", type=float, default=until, help=f"integrate to this w (default {until:g})")
    g.add_argument("--fused", action="store_true", help="fuse D..G into one flow (faster, same map to rounding)")
    g.add_argument("--arch", default="cpu", help="Taichi backend: cpu (default) or cuda")
    g.add_argument("--threads", type=int, default=None, help="CPU threads (default: all cores)")


def _params_from(args) -> Params:
    return Params(**{name: getattr(args, name) for name in PARAM_NAMES})


def _progress_bar(total_hint: str):
    from tqdm import tqdm

    bar = tqdm(total=0, unit="step", unit_scale=True, desc=total_hint, disable=None, leave=False,
               file=sys.stderr)

    def update(done: int, total: int) -> None:
        bar.total = total
        bar.n = done
        bar.refresh()
    return bar, update


def cmd_orbit(args) -> int:
    from .api import integrate

    params = _params_from(args)
    require_allowed(params, args.r0, theta0=args.theta0, pr0=args.pr0)
    bar, update = _progress_bar("orbit")
    try:
        res = integrate(params, r0=args.r0, theta0=args.theta0, pr0=args.pr0, scheme=args.scheme,
                        step=args.step, until=args.until, samples=args.samples, fused=args.fused,
                        escape_radius=args.escape_radius, arch=args.arch, threads=args.threads,
                        progress=update)
    finally:
        bar.close()
    out = res.summary(0)
    if args.samples is not None:
        m = int(res.history_count[0])
        out["samples"] = {k: v[0, :m].tolist() for k, v in res.history.items()}
    if args.json:
        print(json.dumps(out))
        return 0
    f = out["final"]
    print(f"orbit r0 = {args.r0:g}  ({res.scheme}{' fused' if res.fused else ''}, step {args.step:g}, "
          f"{res.arch} x {res.threads} threads)")
    print(f"  status   {out['status']} after {out['steps']} steps, w = {out['w']:g}, tau = {f['tau']:.10g}")
    print(f"  |H+1/2|  max {out['max_dJ']:.3e}, final {out['final_dJ']:.3e}")
    print(f"  final    r = {f['r']:.10g}, theta = {f['theta']:.10g}, p_r = {f['p_r']:.10g}, "
          f"p_theta = {f['p_theta']:.10g}")
    print(f"  wall     {out['wall_s']:.3f} s ({out['steps'] / max(out['wall_s'], 1e-9):.3e} steps/s)")
    return 0


def cmd_bench(args) -> int:
    from .bench import format_table, run_bench

    result = run_bench(orbits=args.orbits, steps=args.steps, threads=args.threads, numpy_steps=args.numpy_steps)
    print(json.dumps(result) if args.json else format_table(result))
    return 0


def _positive_int_list(text: str) -> list[int]:
    try:
        values = [int(v) for v in text.split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(f"invalid list of orbit counts: {text!r}") from None
    if not values or min(values) < 1:
        raise argparse.ArgumentTypeError(f"orbit counts must be >= 1: {text!r}")
    return values


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="nonschw-ti", description=__doc__.splitlines()[0])
    parser.add_argument("--version", action="version", version=f"nonschw-ti {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

    p = sub.add_parser("orbit", help="integrate one orbit and report conservation and final state")
    _add_params(p)
    g = p.add_argument_group("start (theta0, p_r0 given; p_theta > 0 from H = -1/2)")
    g.add_argument("--r0", type=float, default=15.0, help="initial radius (default 15)")
    g.add_argument("--theta0", type=float, default=math.pi / 2, help="initial polar angle (default pi/2)")
    g.add_argument("--pr0", type=float, default=0.0, help="initial radial momentum (default 0)")
    _add_integrator(p, step=1.0, until=1e5)
    p.add_argument("--samples", type=int, default=None, help="keep about N strided samples of the orbit")
    p.add_argument("--escape-radius", type=float, default=1e5, help="stop as escaped beyond this r (default 1e5)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=cmd_orbit)

    p = sub.add_parser("bench", help="orbit-steps per second of the kernels (literal, fused; 1 and all threads)")
    p.add_argument("--orbits", type=_positive_int_list, default=[2, 64, 4096], help="batch sizes (default 2,64,4096)")
    p.add_argument("--steps", type=int, default=20000, help="S4 steps per orbit for the 64-orbit batch (scaled for others)")
    p.add_argument("--threads", type=int, default=None, help="the 'all threads' count (default: all cores)")
    p.add_argument("--numpy-steps", type=int, default=200, help="steps of the NumPy reference (default 200)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=cmd_bench)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except NonschwError as exc:
        print(f"nonschw-ti {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"nonschw-ti {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
