"""The system contract: what a Hamiltonian system provides to the integrators and indicators.

A system is one row, ``System``, registered by name (``register``, ``get_system``, ``SYSTEMS``).
Its state has two degrees of freedom and a clock: four phase coordinates (q1, q2, p1, p2) and the
time its Hamiltonian runs in (the paper's metric: r, theta, p_r, p_theta and the proper time tau;
Henon-Heiles: x, y, p_x, p_y and t). Its parameters are at most ``MAX_PARAMS`` numbers per orbit
(the kernels carry 7; a system with fewer is padded with zeros). This is the kernels' one layout,
so every indicator (the neighbour orbit, 1 to 4 deviation vectors) works on every system.

The NumPy side, plain functions of arrays (state (N, 5), params (N, n_params)):

    hamiltonian(state, params) -> (N,)        H
    gradient(state, params) -> (N, 4)         dH/d(q1, q2, p1, p2) (tangent starts, DOP853)
    energy(params) -> (N,)                    the value of H each orbit keeps (the metric: -1/2)
    start_status(state, params) -> (N,)       Status.OK where an orbit can start, else a code
    neighbour(state, params, d0) -> (nb, ok)  the two-particle FLI's neighbour start
    start(params, a, b) -> (state, status)    a scan's start from two numbers (``start_names``:
                                              the metric's r0 and p_r0; Henon-Heiles' y0 and p_y0)
    time_factor(params, alpha, a) -> (N,)     d(clock)/dw at a start, and with a = None a lower
                                              bound over the orbit (systems with an ``alpha`` kernel option)

and the Taichi side, named by ``kernel`` ("module:attribute", imported only when a kernel is
built, so that this package stays free of Taichi; or a function returning it): a ``KernelSide`` with

    make_step(stages, fused, unroll, tangent) -> step(y, v, p, s) -> bracket
    energy_error(y, p) -> |H - energy|        (every value may be W lanes)
    classify(y, bracket, escape_radius) -> status code after a step

Above ``system/`` and ``integrators/`` nothing names a system: the engine, the indicators and the
API take the ``System`` they are given (default: ``DEFAULT``, the paper's metric).
"""
from __future__ import annotations

import dataclasses
import importlib
from typing import Callable

import numpy as np

from ..errors import NonschwError

#: The parameters per orbit the kernels carry.
MAX_PARAMS = 7
#: The system used where none is named: the paper's deformed Schwarzschild metric.
DEFAULT = "deformed-schwarzschild"


@dataclasses.dataclass(frozen=True)
class System:
    """One Hamiltonian system (module doc)."""

    name: str
    summary: str
    citation: str
    state_names: tuple[str, ...]
    param_names: tuple[str, ...]
    defaults: tuple[float, ...]
    hamiltonian: Callable
    gradient: Callable
    energy: Callable
    start_status: Callable
    neighbour: Callable
    kernel: "str | Callable[[], KernelSide]"
    #: the Poincare section: the coordinate (0 or 1) whose value ``section_at`` defines the plane,
    #: crossed with its momentum positive (``Section.direction`` = +1)
    section_plane: int = 1
    section_at: float = 0.0
    #: the step and the span (in the system's time) a command uses when none is given
    default_step: float = 4.0
    default_span: float = 2e6
    #: the parameter row of an orbit started at a state, from the values given by name (None:
    #: the defaults with the given ones)
    fill_params: "Callable | None" = None
    #: the two numbers a scan starts an orbit from (with the parameters), and the start itself
    start_names: tuple[str, str] = ("r0", "pr0")
    start: "Callable | None" = None
    #: d(clock)/dw (module doc); None: the clock is w
    time_factor: "Callable | None" = None
    #: {name: (description, units or None)} of the parameters, the starts and the state, for
    #: file attributes (geometric units G = c = M = 1 where they hold an "M"), and {name: axis
    #: label with its units} for plots; a name missing from either is shown as itself
    quantities: "dict | None" = None
    labels: "dict | None" = None
    #: what is wrong with a base point {name: value} of the parameters (one line), None if nothing
    problem: "Callable | None" = None
    #: what is wrong with a time transformation's alpha (systems with ``has_alpha``), None if nothing
    alpha_problem: "Callable | None" = None
    #: the keyword options of its ``KernelSide.make_step``, with their defaults: ((name, default),
    #: ...) (the metric: its time transformation, alpha and alpha_path); a kernel is built for
    #: the values a run gives them (``kernel_for``)
    kernel_options: tuple = ()
    #: the start numbers that must be positive (a radius: the black holes' r0), refused in a spec
    #: at or below 0
    positive_starts: tuple[str, ...] = ()
    #: the names of a start state's columns in files (None: the state's names with a 0; the
    #: metric's are r0 theta0 pr0 p_theta0 tau0, as 0.1 named them)
    initial_names: "tuple[str, ...] | None" = None

    def __post_init__(self) -> None:
        if len(self.state_names) != 5:
            raise ValueError(f"system {self.name!r}: a state is 4 phase coordinates and a clock, not "
                             f"{len(self.state_names)} names")
        if not 0 < len(self.param_names) <= MAX_PARAMS or len(self.defaults) != len(self.param_names):
            raise ValueError(f"system {self.name!r}: 1 to {MAX_PARAMS} parameters, each with a default")
        if self.section_plane not in (0, 1):
            raise ValueError(f"system {self.name!r}: section_plane = {self.section_plane!r} must be 0 or 1")
        if len(self.start_names) != 2 or set(self.start_names) & set(self.param_names):
            raise ValueError(f"system {self.name!r}: start_names must be two names apart from the parameters'")
        if not set(self.positive_starts) <= set(self.start_names):
            raise ValueError(f"system {self.name!r}: positive_starts must be among the start names")
        if self.initial_names is not None and len(self.initial_names) != len(self.state_names):
            raise ValueError(f"system {self.name!r}: initial_names must name every state column")
        if not callable(self.kernel) and ":" not in str(self.kernel):
            raise ValueError(f"system {self.name!r}: kernel = {self.kernel!r} must read 'module:attribute'")

    def __hash__(self) -> int:
        # (a kernel is built per system: by its name and its Taichi side; the rows' dicts of
        # names and labels do not make them two systems)
        return hash((self.name, self.kernel))

    def params_array(self, params, n: int | None = None) -> np.ndarray:
        """Parameters as the kernels' (N, MAX_PARAMS) array: a row or rows of this system's
        parameters (fewer columns are padded with zeros)."""
        p = np.atleast_2d(np.asarray(params, dtype=np.float64))
        if p.shape[-1] > MAX_PARAMS or (p.shape[-1] != MAX_PARAMS and p.shape[-1] != len(self.param_names)):
            raise NonschwError(f"params of {self.name} have {len(self.param_names)} columns "
                               f"({', '.join(self.param_names)}), not {p.shape[-1]}")
        if p.shape[-1] < MAX_PARAMS:
            p = np.concatenate([p, np.zeros(p.shape[:-1] + (MAX_PARAMS - p.shape[-1],))], axis=-1)
        return p if n is None else np.broadcast_to(p, (n, MAX_PARAMS)).copy()

    def params_for(self, state, given: dict) -> np.ndarray:
        """The kernels' parameter rows (N, MAX_PARAMS) for orbits started at ``state`` (N, 5)
        with the parameters ``given`` by name (the others: ``fill_params``, else the defaults)."""
        state = np.atleast_2d(np.asarray(state, dtype=np.float64))
        unknown = sorted(set(given) - set(self.param_names))
        if unknown:
            raise NonschwError(f"{self.name} has no parameter {unknown[0]!r} (it has {', '.join(self.param_names)})")
        if self.fill_params is not None:
            row = np.atleast_2d(self.fill_params(state, dict(given)))
        else:
            row = np.array([[given.get(k, d) for k, d in zip(self.param_names, self.defaults)]])
        return self.params_array(row, state.shape[0])

    @property
    def has_alpha(self) -> bool:
        """Whether the time transformation alpha applies: a kernel option ``alpha`` (the paper's
        metric only: its ``sundman``)."""
        return "alpha" in dict(self.kernel_options)

    @property
    def initial_state_names(self) -> tuple[str, ...]:
        """The names of a start state's columns (``initial_names``, else each state name with a 0)."""
        return tuple(self.initial_names or (f"{name}0" for name in self.state_names))

    @property
    def axis_names(self) -> tuple[str, ...]:
        """The names a scan may vary: the parameters, then the two start numbers."""
        return tuple(self.param_names) + tuple(self.start_names)

    def label(self, name: str) -> str:
        """``name`` with its units for a plot's axis (the metric's Q: "Q = qB  [1/M]"), else the name."""
        return (self.labels or {}).get(name, name)

    def starts(self, params, a, b) -> tuple[np.ndarray, np.ndarray]:
        """States (N, 5) and status codes (N,) of orbits started at ``a``, ``b`` (the
        ``start_names``) with parameter rows ``params`` (N, MAX_PARAMS)."""
        if self.start is None:
            raise NonschwError(f"{self.name} has no scan start (System.start)")
        state, status = self.start(params, a, b)
        return state, np.asarray(status, dtype=np.int32)

    @property
    def section_names(self) -> tuple[str, ...]:
        """The columns of a section point: the other coordinate and its momentum, w, the clock,
        dJ, the plane's coordinate and its momentum."""
        n, c = self.state_names, self.section_plane
        return (n[1 - c], n[3 - c], "w", n[4], "dJ", n[c], n[c + 2])

    def energy_error(self, state, params) -> np.ndarray:
        """|H - energy|: the conservation error the kernels track (the metric: |H + 1/2|)."""
        return np.abs(self.hamiltonian(state, params) - self.energy(params))

    def kernel_for(self, **given) -> "SystemKernel":
        """This system's kernel with the options ``given`` (the others at their defaults), as
        ``engine.kernel.KernelConfig`` holds it. An option the system does not have is ignored
        where it is given as 0, False or None and refused otherwise."""
        defaults = dict(self.kernel_options)
        unknown = sorted(k for k, v in given.items() if k not in defaults and v not in (None, 0, False))
        if unknown:
            raise NonschwError(f"the system {self.name} has no kernel option {unknown[0]!r}"
                               f"{' (it has ' + ', '.join(defaults) + ')' if defaults else ''}")
        return SystemKernel(self, tuple((k, type(d)(given[k]) if given.get(k) is not None else d)
                                        for k, d in self.kernel_options))

    def kernel_side(self) -> "KernelSide":
        """The Taichi side (imports Taichi)."""
        if callable(self.kernel):
            side = self.kernel()
        else:
            module, attribute = self.kernel.split(":")
            side = getattr(importlib.import_module(module), attribute)
        if not isinstance(side, KernelSide):
            raise TypeError(f"system {self.name!r}: {self.kernel} is not a KernelSide")
        return side


@dataclasses.dataclass(frozen=True)
class KernelSide:
    """The ti.funcs of a system (module doc)."""

    make_step: Callable
    energy_error: Callable
    classify: Callable


@dataclasses.dataclass(frozen=True)
class SystemKernel:
    """A system as a kernel is built from it: the ``System`` and the values of its kernel options
    (``System.kernel_for``); one hashable value of ``engine.kernel.KernelConfig``."""

    system: System
    options: tuple = ()

    def side(self) -> KernelSide:
        """The system's Taichi side (imports Taichi)."""
        return self.system.kernel_side()

    def make_step(self, stages, fused: bool, unroll: bool, tangent: bool):
        """One step of the scheme with S2 weights ``stages`` (``KernelSide.make_step`` with the options)."""
        return self.side().make_step(stages, fused, unroll, tangent, **dict(self.options))

    def describe(self) -> list[str]:
        """The options that differ from their defaults, in words ("alpha 1.5"; a flag by its name)."""
        defaults = dict(self.system.kernel_options)
        return [name if isinstance(value, bool) else f"{name} {value:g}"
                for name, value in self.options if value != defaults[name]]


_registry: dict[str, System] = {}


def register(system: System) -> System:
    """Make ``system`` known by its name (a second row of one name is refused)."""
    if not isinstance(system, System):
        raise TypeError(f"register takes a System, not {type(system).__name__}")
    known = _registry.get(system.name)
    if known is not None and known != system:
        raise NonschwError(f"a system named {system.name!r} is registered already")
    _registry[system.name] = system
    return system


def unregister(name: str) -> None:
    """Forget a system registered by a test or a session (the shipped ones stay)."""
    if name in SHIPPED:
        raise NonschwError(f"{name!r} is shipped with the package and stays registered")
    _registry.pop(name, None)


def systems(plugins: bool = True) -> dict[str, System]:
    """The registered systems by name: the shipped ones first, then (with ``plugins``) those of
    the installed plugins (``ENTRY_POINTS``; finding them costs tens of ms: a command's ``--help``
    text names the shipped ones and leaves them to the lookup)."""
    _load_shipped()
    if plugins:
        load_plugins()
    return dict(_registry)


def get_system(system: "str | System | None" = None) -> System:
    """A system by name (None: ``DEFAULT``), or the ``System`` given. A name not registered is
    looked for among the installed plugins (``ENTRY_POINTS``) before it is refused."""
    if isinstance(system, System):
        return system
    _load_shipped()
    name = DEFAULT if system is None else system
    if isinstance(name, str) and name not in _registry:
        load_plugins()
    try:
        return _registry[name]
    except (KeyError, TypeError):
        from ..errors import did_you_mean
        broken = "".join(f"; the plugin {ep!r} did not load ({why})" for ep, why in _broken.items())
        raise NonschwError(f"unknown system {name!r}{did_you_mean(str(name), _registry)}; "
                           f"registered: {', '.join(_registry)}{broken}") from None


#: The entry-point group through which an installed package adds systems: each entry point names
#: a ``System``, or a module that defines ``SYSTEM`` (pyproject.toml:
#: ``[project.entry-points."nonschw_ti.systems"]`` ``my-system = "my_package.my_system"``), so that
#: the command line, specs and journals know it as they know the shipped ones.
ENTRY_POINTS = "nonschw_ti.systems"
_plugins: dict = {"loaded": False}
_broken: dict[str, str] = {}


def load_plugins() -> None:
    """Register the systems of the installed plugins (``ENTRY_POINTS``), once per process. A
    plugin that fails to load is skipped and named where its system is asked for."""
    if _plugins["loaded"]:
        return
    _plugins["loaded"] = True
    from importlib.metadata import entry_points

    for ep in entry_points(group=ENTRY_POINTS):
        try:
            found = ep.load()
            system = getattr(found, "SYSTEM", found)
            if not isinstance(system, System):
                raise TypeError(f"{ep.value} is not a System (nor a module defining SYSTEM)")
            if _registry.get(system.name) is not system:
                register(system)
        except Exception as exc:  # noqa: BLE001 - a third party's import may raise anything
            _broken[ep.name] = f"{type(exc).__name__}: {exc}"


#: The modules of the shipped systems (each defines SYSTEM).
SHIPPED = {"deformed-schwarzschild": "nonschw_ti.systems.deformed_schwarzschild",
           "henon-heiles": "nonschw_ti.systems.henon_heiles",
           "reissner-nordstrom": "nonschw_ti.systems.reissner_nordstrom"}


def _load_shipped() -> None:
    for name, module in SHIPPED.items():
        if name not in _registry:
            register(importlib.import_module(module).SYSTEM)
