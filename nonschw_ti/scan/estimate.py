"""What a scan will cost before it starts: its orbits, orbit-steps and memory from the spec alone
(``work``), and the time on this machine from a short calibration run of a sample of its own
orbits (``estimate``: ``nonschw-ti scan SPEC --estimate``).

The orbit-steps of an orbit are the spec's until/step, or for a run in proper time the steps at the
base point's start (``tile.typical_steps``); the calibration runs ``CALIBRATION_WORK`` orbit-steps
of up to ``sample`` orbits spread over the grid, with the spec's indicator, scheme, section and
lanes, after the kernel is built, and scales by the steps the sample's orbits took over those it
was given (orbits that cannot start or end early take fewer; in proper time, an orbit whose
clock runs slower than the base point's takes more). A refined map computes between its
start grid and all of its finest cells: both ends are given. A scan of more than
``UNASKED_ORBIT_STEPS`` is refused unless asked for (``--yes``).
"""
from __future__ import annotations

import dataclasses
import math
import time

import numpy as np

from .spec import ScanSpec
from .spec_toml import map_bytes

#: The orbit-steps above which ``scan`` asks for ``--yes`` (about a day on 2 cores at 1e7/s).
UNASKED_ORBIT_STEPS = 1e12
#: The orbit-steps of a calibration run (about 0.1 to 0.5 s on one core).
CALIBRATION_WORK = 2_000_000


@dataclasses.dataclass(frozen=True)
class Work:
    """A scan's size from its spec alone: the orbits it computes (a refined map: ``fewest`` for its
    start grid, ``orbits`` for every cell), its orbit-steps (of ``orbits``) and memory (bytes)."""

    orbits: int
    fewest: int
    steps_per_orbit: int
    orbit_steps: float
    memory: int


def work(spec: ScanSpec) -> Work:
    """The orbits, orbit-steps and memory of a run of ``spec``."""
    from .tile import typical_steps

    steps = [typical_steps(spec, v.step) for v in spec.variants] if spec.variants else [typical_steps(spec, spec.step)]
    per = int(max(steps))
    fewest = int(np.prod(spec.refine.start)) if spec.refine is not None else spec.n_orbits
    return Work(orbits=spec.n_orbits, fewest=fewest, steps_per_orbit=per, orbit_steps=float(spec.n_orbits) * per,
                memory=int(map_bytes(list(spec.grid_shape) or [spec.n_orbits], spec.refine is not None)))


@dataclasses.dataclass(frozen=True)
class Estimate:
    """``Work`` and the time: the calibrated rate (orbit-steps per second on ``threads``), the
    sample's steps over those it was given (``taken``), and the seconds of the whole run (``low`` for a refined
    map's start grid alone)."""

    work: Work
    rate: float
    taken: float
    threads: int
    sample: int
    seconds: float
    low: float

    def as_json(self) -> dict:
        w = self.work
        return {"orbits": w.orbits, "fewest_orbits": w.fewest, "steps_per_orbit": w.steps_per_orbit,
                "orbit_steps": w.orbit_steps, "memory_bytes": w.memory, "rate": self.rate, "taken": self.taken,
                "threads": self.threads, "sample": self.sample, "seconds": self.seconds, "seconds_low": self.low}


def _calibration_spec(spec: ScanSpec, steps: int) -> ScanSpec:
    """``spec`` run for about ``steps`` steps an orbit, without checkpoints or twins."""
    if spec.until is not None:
        return dataclasses.replace(spec, until=spec.step * steps, checkpoints=(), half_step=0, refine=None)
    scale = steps / max(1, work(spec).steps_per_orbit)
    return dataclasses.replace(spec, until_tau=spec.until_tau * scale, checkpoints=(), half_step=0, refine=None)


def estimate(spec: ScanSpec, *, threads: int | None = None, arch: str = "cpu", lanes: int | None = None,
             sample: int | None = None) -> Estimate:
    """``work(spec)`` and the time of its run on this machine, from a calibration run (the module doc)."""
    from ..engine import runtime
    from .tile import compute_tile, default_tile_size, prepare_kernels, scan_lanes

    threads = runtime.default_threads() if threads is None else int(threads)
    lanes = scan_lanes(spec, default_tile_size(spec, threads), arch, threads) if lanes is None else lanes
    w = work(spec)
    n = min(spec.n_orbits, sample or max(64, 16 * threads * lanes))
    steps = max(100, min(w.steps_per_orbit, CALIBRATION_WORK // n))
    short = _calibration_spec(spec, steps)
    orbits = np.unique(np.linspace(0, spec.n_orbits - 1, n).round().astype(np.int64))
    prepare_kernels(short, arch=arch, threads=threads, lanes=lanes)
    t0 = time.perf_counter()
    result = compute_tile(short, orbits, arch=arch, threads=threads, lanes=lanes)
    wall = max(time.perf_counter() - t0, 1e-9)
    done = float(np.sum(result["steps"]))
    rate = done / wall if done else math.nan
    taken = done / (orbits.size * steps)
    seconds = w.orbit_steps * taken / rate if done else 0.0
    low = seconds * w.fewest / w.orbits
    return Estimate(work=w, rate=rate, taken=taken, threads=threads, sample=int(orbits.size), seconds=seconds, low=low)


def duration(seconds: float) -> str:
    """Seconds in words: '40 s', '12 min', '3.1 h', '2.4 days', '5.1 months'."""
    for limit, unit, size in ((120, "s", 1), (7200, "min", 60), (172800, "h", 3600), (5.3e6, "days", 86400)):
        if seconds < limit:
            return f"{seconds / size:.2g} {unit}" if size > 1 else f"{seconds:.2g} s"
    return f"{seconds / 2.63e6:.2g} months"


def work_line(spec: ScanSpec, w: Work) -> str:
    """orbits, orbit-steps and memory, in one line."""
    from ..resources import gib

    orbits = f"{w.fewest} to {w.orbits} orbits (refined)" if w.fewest != w.orbits else f"{w.orbits} orbits"
    return (f"{spec.name} ({spec.preset or 'no preset'}): {orbits}, {w.orbit_steps:.3g} orbit-steps "
            f"({w.steps_per_orbit} per orbit), about {gib(w.memory)} of memory")


def estimate_line(spec: ScanSpec, e: Estimate) -> str:
    """``work_line`` and the time, in one line."""
    when = (f"{duration(e.low)} to {duration(e.seconds)}" if e.low != e.seconds else duration(e.seconds))
    return (f"{work_line(spec, e.work)}; about {when} on {e.threads} thread{'s' if e.threads != 1 else ''} "
            f"(calibrated here: {e.rate:.3g} orbit-steps/s on {e.sample} of its orbits)")
