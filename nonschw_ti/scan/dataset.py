"""Reading a scan's MCAP journal back as numpy arrays (no re-running)."""
from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import pathlib

import numpy as np

from .. import xarray_io
from ..errors import NonschwError
from ..indicators import REGISTRY, declared_outputs, legacy_outputs, reading
from . import journal
from ..system import Status
from ..system.contract import System, get_system
from .refine import Refine, fill
from .spec import MAX_ORBITS, system_name

#: The per-orbit fields of a tile besides the indicator outputs and the system's parameters and
#: starts (``orbit_fields``).
RUN_FIELDS = ("status", "steps", "w", "tau", "max_dj", "final_dj", "crossings", "panel", "member")


def orbit_fields() -> tuple[str, ...]:
    """The per-orbit fields of a tile: every declared indicator output, then RUN_FIELDS (the
    parameters and starts, in blocks, come under the system's names)."""
    return tuple(declared_outputs()) + RUN_FIELDS


def optional_fields() -> tuple[str, ...]:
    """The outputs that journals of earlier versions may lack (declared ``since`` after 0.1): NaN there."""
    return tuple(name for name, out in declared_outputs().items() if out.since != "0.1")


@dataclasses.dataclass
class Dataset:
    """A stored scan.

    Attributes:
        path, meta (the last /scan/meta as a dict), spec (the resolved spec as a dict),
        n_orbits, present (N,) bool: orbits whose tile is in the file;
        per-orbit arrays (N,) named as in ``orbit_fields()`` and by the system's parameter and
        start names (NaN / -1 where not present; ``params``, ``starts``, or ``ds.Q``);
        sections: {orbit: {the system's section columns (the metric: r, p_r, w, tau, dJ, theta,
        p_theta), its first start name, panel, member, status, crossings}};
        samples: {orbit: {the history's columns (the metric: w, tau, dJ, r, theta, p_r, p_theta,
        fli, megno, newer outputs), its first start name, panel, member, status, scheme, step}}
        (Henon-Heiles: E, y0, py0; sections y, p_y, w, t, dJ, x, p_x);
        tiles: sorted tile indices present; truncated: the file was cut short;
        digest: SHA-256 of the data messages (equal digests = bit-identical data);
        computed (N,) bool: the orbits the journal holds (a refined map's other cells show the
        orbit of their finest computed ancestor, ``scan.refine``; ``present`` is then every cell
        that shows one); level (N,): for a refined map, the level at which the orbit a cell shows
        was computed (-1 where none), None for a dense scan;
        checkpoint_times (K,) and readings (N, K): with [convergence], the map's reading
        (``reads``) at each checkpoint time (NaN where not present; a refined map's other cells
        show their source's, as for every array); None without;
        twin (N,) and twin_step: with [convergence] half_step, the reading of each twin cell's
        orbit run again at sigma/2 (NaN at the other cells), and that step; None without;
        twin_cells (N,) bool: the cells that have a twin; twin_outputs: {name: (N,)} of the other
        outputs the twin keeps (FLI maps: sup_fli), for ``twin_reading``.
    """

    path: pathlib.Path
    meta: dict
    spec: dict
    n_orbits: int
    present: np.ndarray
    arrays: dict
    sections: dict
    samples: dict
    tiles: list
    truncated: bool
    digest: str
    timing: dict
    computed: np.ndarray = None
    level: np.ndarray | None = None
    checkpoint_times: np.ndarray | None = None
    readings: np.ndarray | None = None
    twin: np.ndarray | None = None
    twin_step: float | None = None
    twin_cells: np.ndarray | None = None
    twin_outputs: dict | None = None

    def __post_init__(self):
        if self.computed is None:
            self.computed = self.present.copy()

    @property
    def system(self) -> System:
        """The system the orbits belong to (``system.contract``)."""
        return get_system(system_name(self.spec))

    @property
    def params(self) -> dict[str, np.ndarray]:
        """{parameter name: (N,) values} in the system's names and order (the metric: E, L, Q, k0-k3)."""
        return {k: self.arrays[k] for k in self.system.param_names}

    @property
    def starts(self) -> dict[str, np.ndarray]:
        """{start name: (N,) values}: the two numbers each orbit started from (the metric: r0, pr0)."""
        return {k: self.arrays[k] for k in self.system.start_names}

    @property
    def clock(self) -> str:
        """The name of the system's clock, a column of the samples and section points (the
        metric's tau, Henon-Heiles' t)."""
        return self.system.state_names[-1]

    def __getattr__(self, name: str):
        # a parameter or start by its name: ds.Q, ds.r0 (Henon-Heiles: ds.y0), ``params``/``starts``
        if name.startswith("_") or "spec" not in self.__dict__ or "arrays" not in self.__dict__:
            raise AttributeError(name)
        if name in self.system.axis_names and name in self.arrays:
            return self.arrays[name]
        raise AttributeError(f"{type(self).__name__!r} object has no attribute {name!r}")

    @property
    def refine(self) -> Refine | None:
        """The refinement of a refined map (``scan.refine.Refine``), None for a dense scan."""
        return Refine.from_dict(self.spec["refine"]) if "refine" in self.spec else None

    @property
    def filled(self) -> np.ndarray:
        """Cells that show an ancestor's orbit, not their own (refined maps; all False otherwise)."""
        return self.present & ~self.computed

    @property
    def own_points(self) -> np.ndarray:
        """The points a 1-D plot or reading uses: a refined scan's computed ones (its filled points
        repeat their ancestors' orbits), every point of a dense scan."""
        return self.computed if self.filled.any() else np.ones(self.n_orbits, dtype=bool)

    @property
    def reading_name(self) -> str:
        """Which FLI the classification reads: "final" (the FLI at the end of the run) or
        "first passage" (orbits stopped when the FLI first reached the threshold)."""
        return "first passage" if self.spec["indicator"].get("stop_at_threshold") else "final"

    @property
    def fli(self) -> np.ndarray:
        """FLI per orbit (NaN where not ok or not present) (N,)."""
        return self.arrays["fli"]

    @property
    def sup_fli(self) -> np.ndarray:
        """the largest FLI over the run (NaN in journals of 0.1) (N,)."""
        return self.arrays["sup_fli"]

    @property
    def lyapunov(self) -> np.ndarray:
        """Lyapunov exponent per unit w (N,)."""
        return self.arrays["lyapunov"]

    @property
    def megno(self) -> np.ndarray:
        """mean MEGNO (tangent method) (N,)."""
        return self.arrays["megno"]

    @property
    def status(self) -> np.ndarray:
        """status code (``system.NOT_RUN`` where not present) (N,)."""
        return self.arrays["status"]

    @property
    def steps(self) -> np.ndarray:
        """steps taken (N,)."""
        return self.arrays["steps"]

    @property
    def w(self) -> np.ndarray:
        """final w (N,)."""
        return self.arrays["w"]

    @property
    def tau(self) -> np.ndarray:
        """final proper time (N,)."""
        return self.arrays["tau"]

    @property
    def max_dj(self) -> np.ndarray:
        """max |H + 1/2| over checked steps (N,)."""
        return self.arrays["max_dj"]

    @property
    def final_dj(self) -> np.ndarray:
        """final |H + 1/2| (N,)."""
        return self.arrays["final_dj"]

    @property
    def crossings(self) -> np.ndarray:
        """section crossings found (N,)."""
        return self.arrays["crossings"]

    @property
    def panel(self) -> np.ndarray:
        """panel index in the axes grid (N,)."""
        return self.arrays["panel"]

    @property
    def member(self) -> np.ndarray:
        """member index in its panel (N,)."""
        return self.arrays["member"]

    @property
    def name(self) -> str:
        return self.meta["name"]

    @property
    def kind(self) -> str:
        return self.meta["kind"]

    @property
    def complete(self) -> bool:
        return bool(self.meta.get("complete")) and bool(self.present.all())

    @property
    def axes(self) -> list[dict]:
        return self.spec["axes"]

    @property
    def threshold(self) -> float:
        """The threshold of the map's reading (NaN for a method without a reading)."""
        value = self.spec["indicator"]["threshold"]
        return math.nan if value is None else float(value)

    @property
    def method(self) -> str:
        return self.spec["indicator"]["method"]

    @property
    def reads(self):
        """The output (``indicators.Output``) a map is read by: the FLI for the FLI methods, SALI,
        GALI_2, ...; None for a method without a reading (the spectrum) or a scan that is not a map."""
        return _reads(self.spec)

    @property
    def shows(self):
        """The output a map or a 1-D scan shows: the one it is read by, else its method's first."""
        if self.reads is not None or self.kind != "fli":
            return self.reads or declared_outputs()["fli"]
        return REGISTRY[self.method].outputs[0]

    @property
    def values(self) -> np.ndarray:
        """The values of ``shows`` per orbit (N,)."""
        return self.arrays[self.shows.name]

    def scores(self) -> tuple[np.ndarray, float]:
        """(score, threshold), chaotic where score >= threshold, for readers written for the FLI
        (transitions, refinement): the FLI itself, or minus log10 of a value read below
        (``Output.oriented``)."""
        return self.shows.oriented(self.values, self.threshold)

    @property
    def grid_shape(self) -> tuple:
        return tuple(int(g) for g in self.meta["grid_shape"])

    def grid(self, name: str) -> np.ndarray:
        """A per-orbit array reshaped to the axes grid (FLI scans: one orbit per grid point)."""
        if self.kind != "fli":
            raise NonschwError(f"{self.path}: grid() is for FLI scans; this is a {self.kind} run")
        return self.arrays[name].reshape(self.grid_shape)

    def classification(self) -> np.ndarray:
        """'chaotic' / 'regular' / 'n/a' per orbit by the map's reading (``reads``: FLI >= threshold,
        SALI <= threshold, ...); all 'n/a' without one."""
        if self.reads is None:
            return np.full(self.n_orbits, "n/a")
        return self.reads.read(self.values, self.threshold)

    def reading(self) -> np.ndarray:
        """The robust reading per orbit: for FLI maps 'chaotic' / 'regular' / 'borderline' (the
        instantaneous FLI and the sup-FLI on opposite sides of the threshold) / 'n/a'
        (``indicators.reading``); for other maps their ``classification``."""
        if self.shows.name != "fli":
            return self.classification()
        return reading(self.arrays["fli"], self.arrays["sup_fli"], self.threshold)

    def classes_at(self) -> np.ndarray:
        """(N, K) 'chaotic' / 'regular' / 'n/a' by the map's reading at each checkpoint
        (``checkpoint_times``); a map without [convergence] has none (``NonschwError``)."""
        if self.readings is None:
            raise NonschwError(f"{self.path}: keeps no readings at checkpoints (add [convergence] checkpoints "
                               f"to the spec)")
        out = np.full(self.readings.shape, "n/a", dtype=object)
        for j in range(self.readings.shape[1]):
            out[:, j] = self.reads.read(self.readings[:, j], self.threshold)
        return out

    @property
    def settled_since(self) -> np.ndarray:
        """(N,) the earliest checkpoint time from which a cell's class no longer changes (the
        end time where it changed in the last interval); NaN where the class is 'n/a' at the end."""
        classes = self.classes_at()
        same = classes == classes[:, -1:]
        first = same.shape[1] - np.argmin(same[:, ::-1], axis=1)  # (the start of the trailing run of equal classes)
        first = np.where(same.all(axis=1), 0, first)
        return np.where(classes[:, -1] != "n/a", self.checkpoint_times[first], np.nan)

    def unsettled(self) -> np.ndarray:
        """(N,) bool: cells whose class changed between the last two checkpoints (the last doubling
        with ``checkpoints = K``), among those with a class at both."""
        classes = self.classes_at()
        both = (classes[:, -1] != "n/a") & (classes[:, -2] != "n/a")
        return both & (classes[:, -1] != classes[:, -2])

    def unsettled_fraction(self, z: float = 1.959963984540054) -> dict:
        """The fraction of the computed orbits with a class at the last two checkpoints whose class
        changed between them, with its Wilson score interval (95 % by default): {"fraction",
        "low", "high", "changed", "of", "between"}. Only computed orbits count (a refined map's
        filled cells repeat their sources, so they are not independent trials)."""
        classes = self.classes_at()
        both = self.computed & (classes[:, -1] != "n/a") & (classes[:, -2] != "n/a")
        changed, n = int((both & self.unsettled()).sum()), int(both.sum())
        low, high = wilson_interval(changed, n, z) if n else (None, None)  # (None, not NaN: JSON holds it)
        return {"fraction": changed / n if n else None, "low": low, "high": high, "changed": changed, "of": n,
                "between": [float(self.checkpoint_times[-2]), float(self.checkpoint_times[-1])]}

    def step_agreement(self, z: float = 1.959963984540054) -> dict:
        """How often the map's class at sigma and its twin's at sigma/2 agree ([convergence]
        half_step), on the twin cells with a class at both: {"fraction", "low", "high" (the
        Wilson interval, 95 % by default), "agree", "of", "step", "disagree": [orbits]}."""
        if self.twin is None:
            raise NonschwError(f"{self.path}: has no sigma/2 twin (add [convergence] half_step = true to the spec)")
        at_sigma = self.classification()
        at_half = self.reads.read(self.twin, self.threshold)
        both = self.computed & ~np.isnan(self.twin) & (at_sigma != "n/a") & (at_half != "n/a")
        disagree = np.flatnonzero(both & (at_sigma != at_half))
        n, k = int(both.sum()), int(both.sum()) - disagree.size
        low, high = wilson_interval(k, n, z) if n else (None, None)
        return {"fraction": k / n if n else None, "low": low, "high": high, "agree": k, "of": n,
                "step": self.twin_step, "disagree": [int(o) for o in disagree]}

    def twin_reading(self) -> np.ndarray:
        """The robust reading (``reading``) of the sigma/2 twin per cell: for FLI maps by its FLI
        and sup-FLI; 'n/a' off the twin's cells."""
        if self.twin is None:
            raise NonschwError(f"{self.path}: has no sigma/2 twin (add [convergence] half_step = true to the spec)")
        if self.shows.name == "fli":
            out = reading(self.twin, self.twin_outputs.get("sup_fli"), self.threshold)
        else:
            out = self.reads.read(self.twin, self.threshold)
        return np.where(self.twin_cells, out, "n/a")

    def to_xarray(self):
        """The scan as an ``xarray.Dataset``: FLI scans on one dimension per axis, section and
        orbit scans on an ``orbit`` dimension, NaN-padded section points and samples
        (``nonschw_ti.xarray_io``; needs the ``xarray`` extra)."""
        return xarray_io.dataset_to_xarray(self)


def read_dataset(path, *, tolerate_truncation: bool = True) -> Dataset:
    """Read a scan journal. Raises ``journal.JournalError`` (one line) for unreadable files."""
    path = pathlib.Path(path)
    contents = journal.read_journal(path, tolerate_truncation=tolerate_truncation)
    metas = [m for t, m, _ in contents.messages if t == "/scan/meta"]
    if not metas:
        raise journal.JournalError(f"{path}: holds no /scan/meta; not a scan journal")
    meta = journal.message_arrays(metas[-1])
    spec, n = _checked_meta(path, meta)
    system = _system_of(path, spec)
    fields, optional = orbit_fields(), optional_fields()
    arrays = {k: np.full(n, np.nan) for k in fields + system.param_names + system.start_names}
    held: set = set()  # (the outputs some tile holds: a newer indicator's absent from the whole journal is left out)
    for k in ("status", "steps", "crossings", "panel", "member"):
        arrays[k] = np.full(n, -1, dtype=np.int64)
    present = np.zeros(n, dtype=bool)
    computed_level = np.full(n, -1, dtype=np.int64)
    sections, samples, tiles, timing = {}, {}, set(), {}
    times, readings, twins, twin_step, twin_cells = None, None, {}, None, np.zeros(n, dtype=bool)
    first = system.start_names[0]
    for topic, msg, _ in contents.messages:
        if topic == "/scan/tile":
            d = journal.message_arrays(msg)
            o = d["orbit"]
            named = _check_tile(path, d, n, present, spec, system, fields, optional)
            for k in fields:
                if d[k].size or o.size == 0 or k not in optional:
                    arrays[k][o] = d[k]  # (a field added later is empty in older journals: it stays NaN)
                    held.add(k)
            for k, values in named.items():
                arrays[k][o] = values
            present[o] = True
            computed_level[o] = int(d["level"] or 0)
            tiles.add(int(d["tile"]))
        elif topic == "/section/points":
            d = journal.message_arrays(msg)
            points = _points(path, d, n, "section points", system.section_names)
            sections[int(d["orbit"])] = {**points, first: d["start"], "panel": d["panel"], "member": d["member"],
                                         "status": d["status"], "crossings": d["crossings"]}
        elif topic == "/orbit/samples":
            d = journal.message_arrays(msg)
            points = _points(path, d, n, "samples")
            samples[int(d["orbit"])] = {**points, first: d["start"], "panel": d["panel"], "member": d["member"],
                                        "status": d["status"], "scheme": d["scheme"], "step": d["step"]}
        elif topic == "/scan/readings":
            d = journal.message_arrays(msg)
            if times is None:
                times, readings = d["times"], np.full((n, d["times"].size), np.nan)
            o = d["orbit"]
            if (not np.array_equal(d["times"], times) or d["values"].size != o.size * times.size
                    or (o.size and (o.min() < 0 or o.max() >= n))):
                _corrupt(path, f"readings of tile {int(d['tile'])} do not fit the map's checkpoints")
            readings[o] = d["values"].reshape(o.size, times.size)
        elif topic == "/scan/twin":
            d = journal.message_arrays(msg)
            o = d["orbit"]
            twin_step = float(d["step"]) if twin_step is None else twin_step
            if d["values"].size != o.size or (o.size and (o.min() < 0 or o.max() >= n)):
                _corrupt(path, f"the sigma/2 twin of tile {int(d['tile'])} does not fit the map")
            twins.setdefault(str(d["name"]), np.full(n, np.nan))[o] = d["values"]  # (the first name: the reading)
            twin_cells[o] = True
        elif topic == "/scan/timing":
            timing[int(msg.tile)] = float(msg.wall_s)
    for k in set(optional) - held - set(legacy_outputs()):
        del arrays[k]
    computed, level = present.copy(), None
    if "refine" in spec:
        if readings is not None:
            arrays["readings"] = readings
        arrays, present, level = _filled(spec, n, arrays, present, computed_level, path)
        readings = arrays.pop("readings", None)
    return Dataset(path=path, meta=meta, spec=spec, n_orbits=n, present=present, arrays=arrays, sections=sections,
                   samples=samples, tiles=sorted(tiles), truncated=contents.truncated,
                   digest=journal.data_digest(contents.messages), timing=timing, computed=computed, level=level,
                   checkpoint_times=times, readings=readings, twin=next(iter(twins.values()), None), twin_step=twin_step,
                   twin_cells=twin_cells if twins else None, twin_outputs=dict(list(twins.items())[1:]) if twins else None)


def wilson_interval(k: int, n: int, z: float = 1.959963984540054) -> tuple[float, float]:
    """The Wilson score interval of a proportion k/n (Wilson 1927; Brown, Cai & DasGupta 2001
    recommend it over the normal interval for small n or p near 0 and 1); (nan, nan) for n = 0."""
    if n == 0:
        return math.nan, math.nan
    p, z2 = k / n, z * z
    centre = (p + z2 / (2 * n)) / (1 + z2 / n)
    half = z / (1 + z2 / n) * math.sqrt(p * (1 - p) / n + z2 / (4 * n * n))
    return (0.0 if k == 0 else max(0.0, centre - half)), (1.0 if k == n else min(1.0, centre + half))


#: The status codes a journal may hold (``system.Status``).
KNOWN_STATUS = frozenset(int(s) for s in Status)
KINDS = ("fli", "section", "orbit")


def _corrupt(path, what: str):
    raise journal.JournalError(f"{path}: corrupted journal: {what}")


def _real(value) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def _number(value) -> bool:
    return _real(value) and math.isfinite(value)


def _checked_meta(path, meta: dict) -> tuple[dict, int]:
    """The resolved spec and the orbit count of a journal's meta, checked against each other: the
    spec against its digest (``ScanSpec.digest``), and the parts that readers use for their
    types (axes of known names and finite values, numbers as parameters, a finite threshold)."""
    try:
        spec = json.loads(meta["spec_json"])
        axes = [len(a["values"]) for a in spec["axes"]]
        kind = spec["indicator"]["kind"]
        names = _system_of(path, spec).axis_names
        typed = (all(a["name"] in names and isinstance(a["values"], list) and all(map(_number, a["values"]))
                     for a in spec["axes"])
                 and all(k in names and _real(v) for k, v in spec["params"].items())  # (r0: NaN where
                 # the section or the axes give it)
                 and (_number(spec["indicator"]["threshold"])
                      or (spec["indicator"]["threshold"] is None and _reads(spec) is None)))
    except (ValueError, TypeError, KeyError, AttributeError):
        _corrupt(path, "its stored spec is not a resolved spec")
    texts = [k for k, v in meta.items() if isinstance(v, str) and "\x00" in v]
    if texts:  # (a spec refuses them; netCDF attributes cannot hold them)
        _corrupt(path, f"its {texts[0]} holds a NUL character")
    blob = json.dumps(spec, sort_keys=True, separators=(",", ":")).encode()
    if hashlib.sha256(blob).hexdigest() != meta["spec_digest"]:
        _corrupt(path, "its stored spec does not match its digest")
    if not typed:
        _corrupt(path, "its stored spec holds axes, parameters or a threshold that are not numbers")
    n = int(meta["n_orbits"])
    if meta["kind"] not in KINDS or kind != meta["kind"]:
        _corrupt(path, f"kind {meta['kind']!r} (its spec says {kind!r})")
    shape = [int(g) for g in meta["grid_shape"]]
    if shape != axes:
        _corrupt(path, f"grid shape {shape} but its spec's axes hold {axes}")
    panels = int(np.prod(axes)) if axes else 1
    per = {"fli": 1, "orbit": len(spec["integrator"].get("variants") or [1]),
           "section": len((spec.get("section", {}).get("r0") or [[1]])[0])}[kind]
    if not 1 <= n <= MAX_ORBITS or n != panels * per:
        _corrupt(path, f"{n} orbits, but its spec makes {panels * per}")
    if meta.get("system") != system_name(spec):
        _corrupt(path, f"made for the system {meta.get('system')!r}, but its spec is of {system_name(spec)!r}")
    return spec, n


def _system_of(path, spec: dict) -> System:
    """The registered system a stored spec names (``spec.system_name``)."""
    name = system_name(spec)
    try:
        return get_system(name)
    except NonschwError:
        raise journal.JournalError(f"{path}: made for the system {name!r}, which is not registered here "
                                   "(register it first: nonschw_ti.system.contract.register)") from None


def _reads(spec: dict):
    """The output a map of the stored ``spec`` is read by (``Indicator.reads``), None for a
    method without a reading or a scan that is not a map; a method no longer registered reads
    as the FLI (journals of 0.1 and 0.2 hold FLI methods only)."""
    if spec["indicator"]["kind"] != "fli":
        return None
    row = REGISTRY.get(spec["indicator"]["method"])
    return row.reads if row is not None else declared_outputs()["fli"]


def _check_tile(path, d: dict, n: int, present: np.ndarray, spec: dict, system: System, fields, optional) -> dict:
    """A /scan/tile message is consistent: its orbits in range and new, every column as long as
    them (a field added later may be empty), the blocks of the system's widths, statuses known,
    a refined map's level in range, every orbit at its grid point with the spec's parameters.
    Returns {parameter or start name: (n,) values} from the blocks."""
    o = d["orbit"]
    if o.size and (o.min() < 0 or o.max() >= n):
        _corrupt(path, f"tile {d['tile']} names orbits outside 0..{n - 1}")
    if np.unique(o).size != o.size or present[o].any():
        _corrupt(path, f"tile {d['tile']} names an orbit twice")
    for k in fields:
        if d[k].size != o.size and not (k in optional and d[k].size == 0):
            _corrupt(path, f"tile {d['tile']}: {d[k].size} values of {k} for {o.size} orbits")
    named = {}
    for block, width, names in (("params", "param_width", system.param_names),
                                ("starts", "start_width", system.start_names),
                                ("axes", "axis_width", tuple(a["name"] for a in spec["axes"]))):
        if int(d[width] or 0) != len(names) or d[block].size != o.size * len(names):
            _corrupt(path, f"tile {d['tile']}: {d[block].size} values of {block} ({int(d[width] or 0)} per orbit) "
                           f"for {o.size} orbits of {len(names)}")
        rows = d[block].reshape(o.size, len(names))
        if block == "axes":
            if not all(np.array_equal(rows[:, j], named[k]) for j, k in enumerate(names)):
                _corrupt(path, f"tile {d['tile']}: its axes' values differ from its orbits' {', '.join(names)}")
        else:
            named.update(zip(names, rows.T))
    if not set(np.unique(d["status"]).tolist()) <= KNOWN_STATUS:
        _corrupt(path, f"tile {d['tile']} holds an unknown status code")
    levels = spec["refine"]["levels"] if "refine" in spec else 0
    if not 0 <= int(d["level"] or 0) <= levels:
        _corrupt(path, f"tile {d['tile']} is of level {d['level']}, outside 0..{levels}")
    shape = [len(a["values"]) for a in spec["axes"]]
    per = n // int(np.prod(shape)) if shape else n
    if not (np.array_equal(d["panel"], o // per) and np.array_equal(d["member"], o % per)):
        _corrupt(path, f"tile {d['tile']}: its orbits' panels disagree with the spec's grid")
    at = np.unravel_index(o // per, shape) if shape else ()
    for axis, index in zip(spec["axes"], at):  # every orbit sits at its panel's grid point, exactly
        if not np.array_equal(named[axis["name"]], np.asarray(axis["values"], dtype=np.float64)[index]):
            _corrupt(path, f"tile {d['tile']}: its orbits' {axis['name']} differ from the spec's axis values")
    scanned = {a["name"] for a in spec["axes"]}
    for name in system.param_names:  # and has the spec's parameters elsewhere
        if name not in scanned and not np.all(named[name] == float(spec["params"][name])):
            _corrupt(path, f"tile {d['tile']}: its orbits' {name} differ from the spec's {name}")
    return named


def _points(path, d: dict, n: int, what: str, names: tuple | None = None) -> dict:
    """Section points or samples: of an orbit in range, one block of rows of its columns (the
    system's section columns where ``names`` are given). Returns {column: (rows,) values}."""
    if not 0 <= int(d["orbit"]) < n:
        _corrupt(path, f"{what} of orbit {d['orbit']}, outside 0..{n - 1}")
    columns = list(d["columns"])
    if (not columns or len(set(columns)) != len(columns) or d["values"].size % len(columns)
            or (names is not None and columns != list(names))):
        _corrupt(path, f"{what} of orbit {d['orbit']}: {d['values'].size} values of the columns {columns}")
    rows = d["values"].reshape(-1, len(columns))
    return {c: rows[:, j].copy() for j, c in enumerate(columns)}


def _filled(spec: dict, n: int, arrays: dict, present: np.ndarray, computed_level: np.ndarray, path):
    """A refined map's arrays at full resolution (``refine.fill``): each cell keeps its own grid
    coordinates (the axes' values, panel = cell, member 0)."""
    refine = Refine.from_dict(spec["refine"])
    shape = tuple(len(a["values"]) for a in spec["axes"])
    if shape != refine.fine_shape or int(np.prod(shape)) != n:
        raise journal.JournalError(f"{path}: a refined map of {refine.fine_shape} cells whose axes hold {shape}")
    mesh = np.meshgrid(*[np.asarray(a["values"], dtype=np.float64) for a in spec["axes"]], indexing="ij")
    own = {a["name"]: m.ravel() for a, m in zip(spec["axes"], mesh)}
    own.update(panel=np.arange(n, dtype=np.int64), member=np.zeros(n, dtype=np.int64))
    return fill(refine, arrays, present, computed_level, own)
