"""What the commands share: argument types, the parameter, start and integrator options, the
progress bar and the kernel-build lines on stderr."""
from __future__ import annotations

import argparse
import contextlib
import logging
import math
import os
import re
import sys

from ..engine import runtime
from ..engine.runtime import BUILD_LOG
from ..errors import NonschwError, did_you_mean
from ..integrators.schemes import SCHEMES
from ..systems.deformed_schwarzschild import PARAM_NAMES, Params, require_allowed
from ..system import Status

def _figures_backend() -> None:
    """A command draws its figures into files with Agg (``products.plots``): an MPLBACKEND from
    the environment, which matplotlib checks at its import (a bogus one fails it, and the
    recordings' colours import matplotlib too), is replaced by Agg in the command's process."""
    if "matplotlib" not in sys.modules and os.environ.get("MPLBACKEND"):
        os.environ["MPLBACKEND"] = "agg"


_figures_backend()

#: --lanes help: the default comes from the runtime (halved for batches with fewer orbits per thread).
LANES_HELP = ("orbits per CPU thread, carried as SIMD lanes: 1, 2, 4 or 8; results do not depend on it, bit for bit; "
              f"also NONSCHW_TI_LANES (default {runtime.DEFAULT_LANES}, 4 for sali, gali and spectrum, fewer when a "
              "thread has fewer orbits)")


def finite(text: str) -> float:
    """A finite number (nan and inf are refused where any number is read)."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"invalid number: {text!r}") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"{text!r} is not a finite number")
    return value


def _whole(text: str, minimum: int) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"invalid whole number: {text!r}") from None
    if value < minimum:
        raise argparse.ArgumentTypeError(f"{value} must be >= {minimum}")
    return value


def count(text: str) -> int:
    """A whole number >= 1 (threads, samples, capacity, tile size, steps, workers)."""
    return _whole(text, 1)


def cells(text: str) -> int:
    """A whole number >= 0 (0: none)."""
    return _whole(text, 0)


def polar_angle(text: str) -> float:
    """theta0 in (0, pi): the coordinates fail on the axis."""
    value = finite(text)
    if not 0.0 < value < math.pi:
        raise argparse.ArgumentTypeError(f"{text!r} must lie in (0, pi)")
    return value


#: What argparse must read as a negative number, not an option: -8e-4, -.5, -1E+3, -inf (its own
#: pattern knows only -8 and -0.5, so ``--Q -8e-4`` read -8e-4 as an unknown option).
NEGATIVE_NUMBER = re.compile(r"^-(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?$|^-(inf|infinity|nan)$", re.IGNORECASE)


class Parser(argparse.ArgumentParser):
    """argparse's parser, with one-line errors (exit 2), no abbreviated options (``--thread`` is
    not taken for ``--threads``) and, for a command, its unknown options refused by itself with
    the nearest of its own named."""

    def __init__(self, *args, **kwargs):
        kwargs.setdefault("allow_abbrev", False)
        super().__init__(*args, **kwargs)
        self._negative_number_matcher = NEGATIVE_NUMBER  # (argparse's hook for this; no option looks like one)
        self.command = False  # (a command's parser: ``cli.build_parser`` marks them)

    def parse_known_args(self, args=None, namespace=None):
        namespace, extras = super().parse_known_args(args, namespace)
        if self.command and extras:
            options = [o for o in self._option_string_actions if o.startswith("--")]
            near = next((did_you_mean(e.split("=")[0], options) for e in extras if e.startswith("--")), "")
            self.error(f"unrecognized arguments: {' '.join(extras)}{near}")
        return namespace, extras

    def error(self, message: str):  # one line, exit 2
        self.exit(2, f"{self.prog}: error: {message}\n")


#: What each parameter is (``--help`` and the docs' option tables).
PARAM_HELP = {"E": "energy E = -p_t", "L": "angular momentum L = p_phi", "Q": "Q = qB, the charge times the field",
              "k0": "deformation h(r) = k0 + k1/r + k2/r^2 + k3/r^3: k0", "k1": "deformation: k1",
              "k2": "deformation: k2", "k3": "deformation: k3"}


class _Given(argparse.Action):
    """Store the value and note that the option was given (``given``)."""

    def __call__(self, parser, namespace, values, option_string=None):
        setattr(namespace, self.dest, values)
        namespace.given = set(getattr(namespace, "given", set())) | {self.dest}


def given(args, *names: str) -> list[str]:
    """The options among ``names`` (their dests) that the command line gave."""
    return [n for n in names if n in getattr(args, "given", set())]


def add_params(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("parameters (defaults: Fig. 1 of Zhang et al. 2021)")
    defaults = Params()
    for name in PARAM_NAMES:
        g.add_argument(f"--{name}", type=finite, default=getattr(defaults, name), metavar="X", action=_Given,
                       help=f"{PARAM_HELP[name]} (default {getattr(defaults, name):g})")


def numbers(text: str) -> tuple[float, ...]:
    """Comma-separated finite numbers."""
    return tuple(finite(t.strip()) for t in text.split(","))


def assignment(text: str) -> tuple[str, float]:
    """NAME=X."""
    name, sep, value = text.partition("=")
    if not sep or not name.strip():
        raise argparse.ArgumentTypeError(f"{text!r} must read NAME=X")
    return name.strip(), finite(value)


def add_system(p: argparse.ArgumentParser) -> None:
    """--system, --state and --param: one orbit of another registered system."""
    from ..system.contract import DEFAULT, systems
    g = p.add_argument_group("another system (docs: Systems)")
    g.add_argument("--system", default=DEFAULT, metavar="NAME",
                   help=f"the Hamiltonian system: {', '.join(systems(plugins=False))} (or an installed plugin's); "
                        "another system's --step and --until "
                        "default to its own (henon-heiles: 0.05 to t = 1e4) (default "
                        f"{DEFAULT}, the paper's; the parameter and start options above are its own)")
    g.add_argument("--state", type=numbers, default=None, metavar="Q1,Q2,P1,P2",
                   help="the start of another system: its four phase coordinates (henon-heiles: x,y,p_x,p_y)")
    g.add_argument("--param", type=assignment, action="append", default=[], metavar="NAME=X",
                   help="a parameter of another system, by name (henon-heiles: E, default H at the start)")


def system_start(args):
    """(system, state (1, 5), params (1, 7)) of ``--system``/``--state``/``--param``; refuses the
    paper's own options with another system, and a start the system cannot run."""
    import numpy as np

    from ..system.contract import get_system
    system = get_system(args.system)
    own = given(args, *PARAM_NAMES, "r0", "theta0", "pr0", "alpha")
    if own:
        raise NonschwError(f"--{own[0]} is an option of the paper's metric; {system.name} takes --state and --param")
    if args.state is None or len(args.state) != 4:
        raise NonschwError(f"{system.name} needs --state with its four phase coordinates "
                           f"({','.join(system.state_names[:4])})")
    state = np.array([[*args.state, 0.0]])
    values = dict(args.param)
    unknown = sorted(set(values) - set(system.param_names))
    if unknown:
        raise NonschwError(f"--param {unknown[0]}: {system.name} has the parameters {', '.join(system.param_names)}")
    shown = ",".join(f"{x:g}" for x in args.state)
    with np.errstate(all="ignore"):
        params = system.params_for(state, values)
        h, off = float(system.hamiltonian(state, params)[0]), float(system.energy_error(state, params)[0])
    if not math.isfinite(h):
        raise NonschwError(f"--state {shown}: H is not a finite number there")
    if not off <= 1e-9 * max(1.0, abs(float(system.energy(params)[0]))):
        raise NonschwError(f"--state {shown} is not on the energy of {system.name} "
                           f"(|H - E| = {off:.3g}; E = {float(system.energy(params)[0]):g})")
    status = int(system.start_status(state, params)[0])
    if status:
        raise NonschwError(f"--state {shown}: {system.name} cannot start there ({Status(status).label})")
    return system, state, params


def add_start(p: argparse.ArgumentParser, several: bool = False) -> None:
    g = p.add_argument_group(f"start{'s' if several else ''} (theta0, p_r0 given; p_theta > 0 from H = -1/2)")
    if several:
        g.add_argument("--r0", type=finite, nargs="+", default=[15.0, 50.0], metavar="R", action=_Given,
                       help="initial radii, one orbit each (default 15 50: the two orbits of Fig. 1)")
    else:
        g.add_argument("--r0", type=finite, default=15.0, metavar="R", action=_Given, help="initial radius (default 15)")
    g.add_argument("--theta0", type=polar_angle, default=math.pi / 2, metavar="THETA", action=_Given,
                   help="initial polar angle, in (0, pi) (default pi/2)")
    g.add_argument("--pr0", type=finite, default=0.0, metavar="P", action=_Given,
                   help="initial radial momentum (default 0)")


def add_integrator(p: argparse.ArgumentParser, *, step: float, until: float) -> None:
    g = p.add_argument_group("integrator")
    g.add_argument("--scheme", default="S4", metavar="NAME",
                   help=f"composition scheme: {', '.join(SCHEMES)} (default S4)")
    g.add_argument("--step", type=finite, default=step, metavar="SIGMA", action=_Given,
                   help=f"step sigma in the new time w; a negative step integrates backwards (default {step:g})")
    g.add_argument("--until", type=finite, default=None, metavar="W",
                   help=f"integrate to w = W, rounded up to a whole number of steps; the default applies only "
                        f"when --until-tau is not given (default {until:.0e})".replace("e+0", "e"))
    g.add_argument("--until-tau", type=finite, default=None, metavar="T",
                   help="instead of --until: stop at the first step where the proper time tau reaches T "
                        "(natural for --alpha != 0)")
    g.add_argument("--alpha", type=finite, default=0.0, metavar="A", action=_Given,
                   help="the time transformation d tau = (1 + h) r^A dw, A in [-4, 4] (default 0: the paper's)")
    g.set_defaults(default_until=until)
    g.add_argument("--fused", action="store_true",
                   help="apply D..G as one fused flow (faster; the same map up to rounding)")
    g.add_argument("--arch", default="cpu", metavar="ARCH", help="Taichi backend: cpu or cuda (default cpu)")
    g.add_argument("--threads", type=count, default=None, metavar="N", help="CPU threads (default: all cores)")
    g.add_argument("--lanes", type=int, default=None, choices=(1, 2, 4, 8), metavar="W", help=LANES_HELP)


def add_style(p: argparse.ArgumentParser) -> None:
    p.add_argument("--style", choices=("screen", "paper"), default="screen", metavar="NAME",
                   help="the figures' style: screen, or paper (single-column, 3.4 in wide, 8 pt type, TrueType "
                        "fonts embedded in the PDF, 300 dpi) (default screen)")


def params_from(args) -> Params:
    return Params(**{name: getattr(args, name) for name in PARAM_NAMES})


def run_span(args) -> dict:
    """until / until_tau for the API: exactly one (the command's default until if neither)."""
    if args.until is not None and args.until_tau is not None:
        raise NonschwError("give either --until (in w) or --until-tau (in proper time), not both")
    if args.until_tau is not None:
        return {"until_tau": args.until_tau, "alpha": args.alpha}
    return {"until": args.default_until if args.until is None else args.until, "alpha": args.alpha}


def require_start(params: Params, args, r0: float) -> None:
    require_allowed(params, r0, theta0=args.theta0, pr0=args.pr0)


def json_float(x) -> float | None:
    x = float(x)
    return None if math.isnan(x) else x


class LazyBar:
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


def progress_bar(total_hint: str):
    bar = LazyBar(total_hint)
    return bar, bar.update


class BuildLine(logging.Handler):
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
def build_lines(args):
    """Say on stderr which kernels are built and how long that took (not with --json)."""
    if getattr(args, "json", False):
        yield
        return
    handler = BuildLine(args.command)
    level, BUILD_LOG.level = BUILD_LOG.level, logging.INFO
    BUILD_LOG.addHandler(handler)
    try:
        yield
    finally:
        BUILD_LOG.removeHandler(handler)
        BUILD_LOG.setLevel(level)
