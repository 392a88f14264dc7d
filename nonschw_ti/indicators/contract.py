"""The indicator contract: what an indicator module declares, and the hooks the kernel calls.

An indicator is one module with one ``Indicator`` row (registered in ``indicators.REGISTRY``).
It is either

- a **carrier**, which decides how an orbit is stepped and what rides along with it (nothing,
  a neighbour orbit, a deviation vector): at most one per run, chosen by ``indicator=``; or
- an **observer**, which reads the carrier's FLI (e.g. the sup-FLI); every registered
  observer whose ``requires`` the carrier provides runs with it.

Per orbit, the kernel keeps an ``aux`` state of the carrier's ``aux_width`` floats (its
companion: 5 for a neighbour orbit, 4K for K deviation vectors) and an accumulator vector; each
indicator owns the ``columns`` of it that start at its ``offset``
(starting at ``initial``, default 0). The hooks are ``ti.func``s built by ``make_hooks(ctx)``
for a ``HookContext``:

carrier   advance(y, aux, p, s, escape_radius) -> status code   step the orbit (and companion)
          update(y, aux, acc, k, d0) -> status code            after a step that passed the
                                                               checks; may only fail (non-finite)
                                                               before it changes anything
          fli(acc) -> f64                                      FLI carriers: the current FLI (per-
                                                               step observers)
          value(acc) -> f64                                    the current value of the output it
                                                               reads by (``reads``; default: fli),
                                                               for the stop at the threshold
          peak(acc) -> f64                                     the largest FLI so far (FLI(0) = 0
                                                               included)
          refresh(aux, acc)                                    optional: bring readings that are
                                                               costly and a function of the
                                                               companion alone up to date in acc;
                                                               the kernel calls it only where they
                                                               are read (a history row, the stop,
                                                               the end of a launch)
both      history(acc, k, s) -> ti.Vector                      the values so far of its outputs
                                                               with a history column, in order
observer  settle(acc, peak)                                     at the end of every launch, with
                                                               the carrier's peak(acc)
          observe(acc, fli, k)                                  after every accepted step, with
                                                               the carrier's fli(acc)

The readings are taken only where they are used: a carrier may keep cheap per-step quantities
(the two-particle distance ratio) and take the logarithm in ``fli``/``peak``. A per-step
``observe`` makes the kernel read ``fli`` after every step (a logarithm per step for the
two-particle FLI); an observer that only needs the running maximum uses ``settle``.

Hooks are written without branches on values (``ti.select``, ``lanemath``'s functions instead of
libm calls): the kernel calls them with every value either an f64 or a ti.Vector of W orbits
(SIMD lanes), and a lane that must not change is restored by the kernel afterwards.

An indicator module imports Taichi only where it builds its hooks (inside ``make_hooks``): its
row, its outputs and its NumPy side are read without Taichi (by the readers of stored runs).

On the NumPy side, ``start(state, params, d0)`` gives the companion's start and which orbits can
start, and ``finish(acc, steps, sigma, ok)`` turns the final accumulators into the stored outputs
(NaN where the orbit's status is not ok).
"""

import dataclasses
from typing import Callable

import numpy as np

from ..system import Status

ROLES = ("carrier", "observer")
#: The status codes hooks return (``system.Status``, as the plain ints the kernels compare).
OK, NONFINITE = int(Status.OK), int(Status.NONFINITE)
#: How an output reads against a threshold: chaotic above it, below it, or no reading.
READINGS = ("above", "below", None)
#: The journal field numbers of the outputs of 0.1 and 0.2 (fli, lyapunov, megno; sup_fli); a
#: new output takes a number from FIRST_FREE_FIELD up, once and for ever.
LEGACY_FIELDS = (16, 17, 18, 26)
FIRST_FREE_FIELD = 100


@dataclasses.dataclass(frozen=True)
class Output:
    """One per-orbit result, declared once by the indicator that produces it: the journal's
    field, the stored dataset's array, the xarray/netCDF variable and its attributes, ``compare``
    and the command line's JSON are made from this.

    Attributes:
        name: the name everywhere (``OrbitResult.outputs``, the journal, ``Dataset.arrays``, xarray).
        long_name, units: its description (CF attributes; units in M = 1, None if it has none).
        field: its field number in the journal's ScanTile message (LEGACY_FIELDS or from
            FIRST_FREE_FIELD up), never reused for another output.
        chaotic: how it reads against a threshold ("above": chaotic at or above it, "below": chaotic
            at or below it), or None (not read alone); threshold: the threshold it reads against by default.
        since: the package version whose journals first hold it (older journals read as NaN).
        history: whether a run's history (``samples``) has a column of its value so far (the
            indicator's ``history`` hook gives it; legacy outputs: fli, megno).
    """

    name: str
    long_name: str
    units: str | None
    field: int
    chaotic: str | None = None
    threshold: float | None = None
    since: str = "0.1"
    history: bool = False

    def __post_init__(self) -> None:
        if (self.chaotic is None) != (self.threshold is None):
            raise ValueError(f"output {self.name}: a reading needs both chaotic and threshold")
        if not self.name.isidentifier():
            raise ValueError(f"output {self.name!r}: the name must be an identifier (it is a journal field)")
        if self.field not in LEGACY_FIELDS and self.field < FIRST_FREE_FIELD:
            raise ValueError(f"output {self.name}: journal field {self.field} is taken; new outputs take "
                             f"{FIRST_FREE_FIELD} and up")
        if self.chaotic not in READINGS:
            raise ValueError(f"output {self.name}: chaotic = {self.chaotic!r} is not one of {READINGS}")
        if self.chaotic == "below" and not self.threshold > 0.0:
            raise ValueError(f"output {self.name}: an output read below its threshold is a positive quantity "
                             f"falling by decades (SALI, GALI); threshold {self.threshold!r} must be > 0")

    def read(self, values, threshold: float | None = None) -> np.ndarray:
        """'chaotic' or 'regular' per value against ``threshold`` (default its own), 'n/a' where NaN."""
        values = np.asarray(values, dtype=np.float64)
        limit = self.threshold if threshold is None else threshold
        chaotic = values >= limit if self.chaotic == "above" else values <= limit
        return np.where(np.isnan(values), "n/a", np.where(chaotic, "chaotic", "regular"))

    @property
    def log_scale(self) -> bool:
        """Whether maps and curves show it by decades (an output read below a threshold: SALI, GALI)."""
        return self.chaotic == "below"

    def shown(self, values) -> np.ndarray:
        """``values`` as maps and curves show them: log10 where ``log_scale``, else as they are."""
        values = np.asarray(values, dtype=np.float64)
        if not self.log_scale:
            return values
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.log10(values)

    @property
    def shown_label(self) -> str:
        return f"log10 {self.name}" if self.log_scale else self.name

    def oriented(self, values, threshold: float | None = None) -> tuple[np.ndarray, float]:
        """(score, its threshold) with chaotic where score >= threshold, whichever side this
        output reads chaotic on: the values themselves (above), or minus their log10 (below, so
        that a margin is in decades). For readers written for the FLI (refinement, transitions)."""
        score = np.asarray(values, dtype=np.float64) if self.chaotic == "above" else -self.shown(values)
        return score, self.score_threshold(threshold)

    def score_threshold(self, threshold: float | None = None) -> float:
        """``threshold`` (default its own) on the scale of ``oriented``."""
        limit = self.threshold if threshold is None else float(threshold)
        return limit if self.chaotic == "above" else -float(np.log10(limit))


#: The outputs the FLI carriers share (the FLI of Froeschle, Lega & Gonczi 1997 and lambda).
FLI = Output("fli", "fast Lyapunov indicator", "1", 16, chaotic="above", threshold=6.0, history=True)
LYAPUNOV = Output("lyapunov", "Lyapunov exponent per unit w", "1/M", 17)


@dataclasses.dataclass(frozen=True)
class HookContext:
    """What ``make_hooks`` builds on: the composed steps and the indicator's first column."""

    step: Callable          # step(y, v, p, s) -> bracket: one step of the scheme (v unused)
    step_tangent: Callable  # the same step carrying a deviation vector v by the exact tangent map
    offset: int             # first accumulator column of this indicator
    classify: Callable      # classify(y, bracket, escape_radius) -> status code: the system's rules


@dataclasses.dataclass(frozen=True)
class Hooks:
    """The ``ti.func``s of one indicator (None where the role has no such hook)."""

    advance: Callable | None = None
    update: Callable | None = None
    fli: Callable | None = None
    value: Callable | None = None
    peak: Callable | None = None
    refresh: Callable | None = None
    history: Callable | None = None
    observe: Callable | None = None
    settle: Callable | None = None


@dataclasses.dataclass(frozen=True)
class Indicator:
    """One indicator: its name, role, accumulator columns, outputs and hooks (module doc).

    Attributes:
        name: the registry name ("two-particle", "tangent", "sup-fli", ...).
        role: "carrier" or "observer".
        columns: its accumulator columns, in order.
        initial: the columns' values at the start (default: all 0).
        outputs: the per-orbit results it produces, each an ``Output`` declaration.
        make_hooks: ``make_hooks(ctx: HookContext) -> Hooks``.
        finish: ``finish(acc: dict[column, (N,)], steps (N,), sigma (N,), ok (N,)) -> {output: (N,)}``.
        start: carriers with a companion: ``start(state (N, 5), params (N, 7), d0) -> (aux (N, aux_width), ok (N,))``.
        aux_width: carriers: the floats of the companion state (5: a neighbour orbit; 4K: K
            deviation vectors, which the system's tangent maps carry; 0: none).
        requires: observers: the carrier outputs they read (e.g. ("fli",)).
        steps_per_step: carriers: scheme steps per orbit step (2: the orbit and a neighbour orbit).
        lanes: carriers: the most orbits a CPU thread carries as SIMD lanes by default (an
            explicit ``lanes=`` may ask for more; results do not depend on it). Measured on AVX2
            (16 registers): companions of two or more deviation vectors run faster at 4 lanes than
            at 8 (GALI 2.50 against 2.24e6 orbit-steps/s; SALI 4.57 against 4.26e6, one thread,
            interleaved runs), the others at 8 (``runtime.DEFAULT_LANES``).
        aliases: other names it answers to (``indicators.carrier``: a spec's ``kind``, ``--method``).
        driver: carriers read from whole runs rather than step by step (the REM: a run and its
            return): ``driver(propagate, state, params, sigma, n_steps, **options) -> OrbitResult``,
            which ``api.propagate`` hands the whole call; its kernels are plain ones.
        summary: one line for docs and ``--help``; citation: where the definition comes from.
    """

    name: str
    role: str
    columns: tuple[str, ...]
    outputs: tuple[Output, ...]
    make_hooks: Callable
    finish: Callable
    start: Callable | None = None
    aux_width: int = 0
    requires: tuple[str, ...] = ()
    initial: tuple[float, ...] = ()
    steps_per_step: int = 1
    lanes: int = 8
    aliases: tuple[str, ...] = ()
    summary: str = ""
    citation: str = ""
    driver: Callable | None = None

    def __post_init__(self) -> None:
        if self.role not in ROLES:
            raise ValueError(f"indicator {self.name}: role {self.role!r} not in {ROLES}")
        if not all(isinstance(o, Output) for o in self.outputs):
            raise ValueError(f"indicator {self.name}: outputs must be Output declarations")
        if (self.start is None) != (self.aux_width == 0):
            raise ValueError(f"indicator {self.name}: a companion needs both a start and an aux_width")
        if self.initial and len(self.initial) != len(self.columns):
            raise ValueError(f"indicator {self.name}: {len(self.initial)} initial values for "
                             f"{len(self.columns)} columns")

    @property
    def start_values(self) -> tuple[float, ...]:
        """The columns' values at the start."""
        return tuple(self.initial) if self.initial else (0.0,) * len(self.columns)

    @property
    def output_names(self) -> tuple[str, ...]:
        return tuple(o.name for o in self.outputs)

    @property
    def has_fli(self) -> bool:
        return "fli" in self.output_names

    @property
    def reads(self) -> Output | None:
        """The output it is read by: its first with a reading (``Output.chaotic``), or None."""
        return next((o for o in self.outputs if o.chaotic is not None), None)

    @property
    def history_outputs(self) -> tuple[Output, ...]:
        """Its outputs with a history column, in order (what its ``history`` hook gives)."""
        return tuple(o for o in self.outputs if o.history)


def deviation_advance(ctx: HookContext, width: int):
    """The ``advance`` hook of a carrier whose companion is ``width`` = 4K floats, K deviation
    vectors: one step of the orbit carrying them by the exact tangent map (one Jacobian per
    sub-flow for all K), then the orbit's status."""
    from .._taichi import ti

    @ti.func
    def advance(y: ti.template(), aux: ti.template(), p: ti.template(), s, escape_radius: ti.f64):
        v = [aux[c] for c in ti.static(range(width))]  # (a copy: the list holds new variables)
        bmin = ctx.step_tangent(y, v, p, s)
        for c in ti.static(range(width)):
            aux[c] = v[c]
        return ctx.classify(y, bmin, escape_radius)
    return advance


def gram_schmidt(count: int):
    """A ``ti.func`` ``norms = orthonormalise(u)`` for a list ``u`` of ``count`` deviation vectors
    (4 floats each): modified Gram-Schmidt in order, in place; returns the norm of each vector
    after its projections, before its normalisation (the diagonal of R in u = QR). A norm below
    1e-300 (a vector dependent on the ones before) divides as 1e-300, leaving a zero vector."""
    from .._taichi import ti

    @ti.func
    def orthonormalise(u: ti.template()):
        norms = [u[0] * 0.0 for _ in ti.static(range(count))]
        for i in ti.static(range(count)):
            for j in ti.static(range(i)):
                d = u[4 * i] * u[4 * j]
                for c in ti.static(range(1, 4)):
                    d += u[4 * i + c] * u[4 * j + c]
                for c in ti.static(range(4)):
                    u[4 * i + c] -= d * u[4 * j + c]
            n2 = u[4 * i] * u[4 * i]
            for c in ti.static(range(1, 4)):
                n2 += u[4 * i + c] * u[4 * i + c]
            norms[i] = ti.sqrt(n2)
            for c in ti.static(range(4)):
                u[4 * i + c] = u[4 * i + c] / ti.max(norms[i], 1e-300)
        return norms
    return orthonormalise


def _plain_hooks(ctx: HookContext) -> Hooks:
    from .._taichi import ti
    from ..integrators.lanemath import full_like

    @ti.func
    def advance(y: ti.template(), aux: ti.template(), p: ti.template(), s, escape_radius: ti.f64):
        v = [full_like(y[0], 0.0) for _ in ti.static(range(4))]  # (no deviation vector: plain steps)
        return ctx.classify(y, ctx.step(y, v, p, s), escape_radius)

    @ti.func
    def update(y: ti.template(), aux: ti.template(), acc: ti.template(), k, d0: ti.f64):
        return 0

    return Hooks(advance=advance, update=update)


#: Plain stepping: the carrier of a run without an indicator (not in the registry).
PLAIN = Indicator(name="plain", role="carrier", columns=(), outputs=(), make_hooks=_plain_hooks,
                  finish=lambda acc, steps, sigma, ok: {}, summary="no indicator: the orbit alone")


def masked(values: np.ndarray, keep: np.ndarray) -> np.ndarray:
    """``values`` where ``keep``, NaN elsewhere (indicators of orbits that are not ok are missing)."""
    with np.errstate(all="ignore"):
        return np.where(keep, values, np.nan)
