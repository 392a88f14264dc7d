"""The scan specification as data: a frozen, fully resolved ``ScanSpec`` (system, base point,
integrator, indicator, axes, section orbits, refinement, claims and statements), its digest and
its orbit table. Reading, checking and writing the TOML form is ``spec_toml``.

A spec names its quantities as its system does (``System.axis_names``: the paper's E L Q k0..k3
r0 pr0; Henon-Heiles' E y0 py0); the journal stores them under those names (``scan.journal``).
"""
from __future__ import annotations

import dataclasses
import hashlib
import json
import re

import numpy as np

from ..errors import NonschwError
from ..indicators import carrier
from ..system.contract import DEFAULT, MAX_PARAMS, System, get_system
from .refine import Refine


def system_name(resolved: dict) -> str:
    """The system a resolved spec (``ScanSpec.resolved``) is of: a spec of the paper's metric
    names none (its digests predate systems)."""
    return resolved.get("system", DEFAULT)


#: The most orbits one scan may hold (a 10^4 x 10^4 map).
MAX_ORBITS = 10**8
#: A spec's name: it names the output files.
NAME_PATTERN = re.compile(r"[A-Za-z0-9._-]{1,100}")
KINDS = ("fli", "section", "orbit")
TRENDS = ("stronger", "weaker")
SIDES = ("above", "below")
STATES = ("chaotic", "regular")


class SpecError(NonschwError):
    """A scan specification that cannot be used (one line naming the file and the key)."""


@dataclasses.dataclass(frozen=True)
class Axis:
    name: str
    values: tuple[float, ...]

    @property
    def num(self) -> int:
        return len(self.values)


@dataclasses.dataclass(frozen=True)
class Claim:
    """A statement of the paper about a 1-D scan: "when <axis> is <side> <value>, the orbits are
    <state>" (e.g. Fig. 6a: Q above 8.5e-4, chaotic), with the caption's words in ``text``."""

    figure: str
    text: str
    axis: str
    value: float
    side: str
    state: str


@dataclasses.dataclass(frozen=True)
class Statement:
    """A qualitative statement of the paper about the panels of a 1-D scan: along the axis values
    in the order listed, chaos gets ``trend`` ("stronger" or "weaker"), in the words of ``text``
    (e.g. Fig. 3: L = 3.85, 4, 4.4, "chaos is weakened as L increases")."""

    figure: str
    text: str
    trend: str


@dataclasses.dataclass(frozen=True)
class Variant:
    scheme: str
    step: float


@dataclasses.dataclass(frozen=True)
class ScanSpec:
    """A resolved scan: base point, integrator, indicator, axes and (for sections) orbits."""

    name: str
    description: str
    params: dict
    scheme: str
    step: float
    until: float | None
    fused: bool
    variants: tuple[Variant, ...]
    kind: str
    method: str
    d0: float
    threshold: float | None  # (None: a map of a method without a reading)
    samples: int | None
    axes: tuple[Axis, ...]
    section_r0: tuple[float, ...]
    capacity: int
    preset: str | None
    presets: tuple[str, ...]
    source: str
    alpha: float = 0.0
    until_tau: float | None = None
    stop_at_threshold: bool = False
    refine: Refine | None = None  # a refined map (``scan.refine``): computed level by level
    claims: tuple = ()  # Claim rows; not part of the digest (they judge results, they do not make them)
    statements: tuple = ()  # Statement rows; not part of the digest either
    system: str = DEFAULT  # a registered system's name (``system.contract``)
    checkpoints: tuple[float, ...] = ()  # [convergence]: times before the end (the run's clock) with readings
    half_step: int = 0  # [convergence]: the sigma/2 twin on every half_step-th cell (a refined map: 1, its start grid)

    def twin_orbits(self) -> np.ndarray:
        """The orbits whose sigma/2 twin a map with ``[convergence] half_step`` runs (sorted flat
        indices): a refined map's start grid, or every ``half_step``-th cell along each axis of a
        dense one; none without."""
        if not self.half_step:
            return np.zeros(0, dtype=np.int64)
        if self.refine is not None:
            return np.sort(self.refine.points(0).ravel()).astype(np.int64)
        idx = np.ix_(*[np.arange(0, n, self.half_step) for n in self.grid_shape])
        return np.sort(np.ravel_multi_index(idx, self.grid_shape).ravel()).astype(np.int64)

    @property
    def checkpoint_times(self) -> tuple[float, ...]:
        """The times at which a map with ``[convergence]`` keeps its reading: the checkpoints and
        the end (until or until_tau); () without."""
        return (*self.checkpoints, self.until if self.until is not None else self.until_tau) if self.checkpoints else ()

    @property
    def model(self) -> System:
        """The ``System`` the orbits belong to."""
        return get_system(self.system)

    def kernel_options(self) -> dict:
        """{option: value} of the system's kernel options in this spec's runs (the metric's alpha
        and alpha_path; ``System.kernel_for``)."""
        return dict(self.model.kernel_for(alpha=self.alpha).options)

    @property
    def grid_shape(self) -> tuple[int, ...]:
        return tuple(a.num for a in self.axes)

    @property
    def n_panels(self) -> int:
        return int(np.prod(self.grid_shape)) if self.axes else 1

    @property
    def orbits_per_panel(self) -> int:
        if self.kind == "section":
            return len(self.section_r0[0])
        if self.kind == "orbit":
            return len(self.variants)
        return 1

    @property
    def n_orbits(self) -> int:
        return self.n_panels * self.orbits_per_panel

    @property
    def reads(self):
        """The output a map of this spec is read by (``Indicator.reads``), None for a method
        without a reading or a scan that is not a map."""
        return carrier(self.method).reads if self.kind == "fli" else None

    def scores(self, arrays: dict) -> tuple[np.ndarray, float]:
        """(score, threshold) of per-orbit ``arrays`` by this map's reading, chaotic where score >=
        threshold (``Output.oriented``: the FLI itself; minus log10 of SALI, GALI_2)."""
        return self.reads.oriented(arrays[self.reads.name], self.threshold)

    def resolved(self) -> dict:
        """Everything that determines the results, as plain JSON-able data."""
        integrator = {"scheme": self.scheme, "step": self.step, "until": self.until, "fused": self.fused,
                      "variants": [dataclasses.asdict(v) for v in self.variants]}
        if self.alpha != 0.0 or self.until_tau is not None:  # (absent keys keep older digests valid)
            integrator.update(alpha=self.alpha, until_tau=self.until_tau)
        return {
            **({"system": self.system} if self.system != DEFAULT else {}),  # (the metric's digests hold)
            "name": self.name, "description": self.description, "params": self.params,
            "integrator": integrator,
            "indicator": {"kind": self.kind, "method": self.method, "d0": self.d0,
                          "threshold": self.threshold, "samples": self.samples,
                          **({"stop_at_threshold": True} if self.stop_at_threshold else {})},  # (older digests hold)
            "axes": [{"name": a.name, "values": list(a.values)} for a in self.axes],
            "section": {"r0": [list(r) for r in self.section_r0], "capacity": self.capacity},
            "preset": self.preset,
            **({"refine": self.refine.as_dict()} if self.refine is not None else {}),  # (older digests hold)
            **({"convergence": {**({"checkpoints": list(self.checkpoints)} if self.checkpoints else {}),
                                **({"half_step": self.half_step} if self.half_step else {})}}
               if self.checkpoints or self.half_step else {}),  # (and here)
        }

    def digest(self) -> str:
        """SHA-256 of the resolved spec: two runs with the same digest compute the same thing."""
        blob = json.dumps(self.resolved(), sort_keys=True, separators=(",", ":")).encode()
        return hashlib.sha256(blob).hexdigest()

    def orbit_table(self):
        """Per-orbit (params (N, 7), a (N,), b (N,), panel index (N,), member index (N,)): the
        kernels' parameter rows (zero-padded) and the two start numbers (``System.start_names``:
        the metric's r0 and p_r0).

        Orbit o belongs to panel o // orbits_per_panel (a flat index into the axes grid, C
        order) and is member o % orbits_per_panel of it (section orbit or integrator variant)."""
        model = self.model
        base = dict(self.params)
        n_pan, per = self.n_panels, self.orbits_per_panel
        cols = {k: np.full(n_pan, float(base[k])) for k in model.axis_names}
        if self.axes:
            mesh = np.meshgrid(*[np.asarray(a.values) for a in self.axes], indexing="ij")
            for a, m in zip(self.axes, mesh):
                cols[a.name] = m.ravel().astype(np.float64)
        panel = np.repeat(np.arange(n_pan), per)
        member = np.tile(np.arange(per), n_pan)
        params = np.zeros((panel.size, MAX_PARAMS))
        for j, k in enumerate(model.param_names):
            params[:, j] = cols[k][panel]
        first, second = model.start_names
        a = cols[first][panel].copy()
        if self.kind == "section":
            a = np.asarray(self.section_r0, dtype=np.float64)[panel, member]
        return params, a, cols[second][panel].copy(), panel, member


def differing_keys(a: ScanSpec, b: ScanSpec) -> list[str]:
    """The dotted keys of the resolved specs where ``a`` and ``b`` differ (e.g. ["integrator.until"])."""
    ra, rb = a.resolved(), b.resolved()
    out = []
    for table in sorted(set(ra) | set(rb)):
        va, vb = ra.get(table), rb.get(table)
        if isinstance(va, dict) and isinstance(vb, dict):
            out += [f"{table}.{k}" for k in sorted(set(va) | set(vb)) if va.get(k) != vb.get(k)]
        elif va != vb:
            out.append(table)
    return out
