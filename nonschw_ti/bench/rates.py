"""Kernel rates: S4 orbit-steps per second of the batch kernels on the Fig. 6a orbits (sigma = 4).

Variants (``VARIANTS``): the literal seven-operator product, the fused one, and the indicators
on the literal product (the two FLI methods: a neighbour orbit, or the exact tangent map; SALI,
GALI, the Lyapunov spectrum). ``time_kernel`` times one of them on a batch (the full bench runs
each on one thread and on all threads for several batch sizes, ``bench.suite``); ``lane_sweep``
times each at W = 1, 2, 4, 8 lanes on one thread. The kernels run with |H + 1/2| checked only at
the end of each launch (plain stepping, as a C loop would). ``scan_efficiency``: the share of an
end-to-end scan's wall time spent in its kernels.
"""
from __future__ import annotations

import tempfile
import time

import numpy as np

from ..api import propagate
from ..engine import runtime
from ..indicators import carrier
from ..scan import find_spec, load_spec, run_scan
from ..systems.deformed_schwarzschild import Params, initial_states
from ..system import Status


FIG6A = Params(E=0.9915, L=4.0, Q=8e-4, k0=1e-4, k1=1e-2, k2=0.1, k3=1.0)
SIGMA = 4.0


def fig6a_batch(n: int):
    """n orbits of Fig. 6a, r0 = 70, Q spread over [5e-4, 1.2e-3] (as the C baseline)."""
    q = 5e-4 + 7e-4 * np.arange(n) / max(n - 1, 1)
    params = np.tile(FIG6A.as_row(), (n, 1))
    params[:, 2] = q
    state, status = initial_states(params, 70.0)
    return state, params, status


#: (name, fused, indicator) of the timed variants; the FLI variants use the literal product.
VARIANTS = (("literal", False, None), ("fused", True, None),
            ("fli-two-particle", False, "two-particle"), ("fli-tangent", False, "tangent"), ("sali", False, "sali"),
            ("gali", False, "gali"), ("spectrum", False, "spectrum"))


def time_kernel(n: int, steps: int, variant: tuple, threads: int, lanes: int | None = None) -> dict:
    name, fused, indicator = variant
    state, params, status = fig6a_batch(n)
    most = carrier(indicator).lanes if indicator is not None else None
    lanes = runtime.default_lanes("cpu", n / threads, most) if lanes is None else int(lanes)
    opts = dict(fused=fused, indicator=indicator, threads=threads, lanes=lanes)
    propagate(state, params, SIGMA, 10, dj_stride=10, **opts)  # compile
    c0 = time.process_time()
    res = propagate(state, params, SIGMA, steps, dj_stride=steps, status=status, **opts)
    cpu = time.process_time() - c0
    done = int(res.steps.sum())
    return {"variant": name, "threads": threads, "orbits": n, "steps": steps, "lanes": lanes,
            "orbit_steps_per_s": done / res.wall_s, "cpu_per_wall": cpu / res.wall_s, "wall_s": res.wall_s}


def lane_sweep(steps: int, variants=VARIANTS, n: int = 64) -> list[dict]:
    """One thread, ``n`` orbits: each variant at W = 1, 2, 4, 8 lanes, with its speed-up over W = 1."""
    runtime.ensure("cpu", 1)
    rows = []
    for variant in variants:
        one = None
        for lanes in runtime.LANES:
            row = time_kernel(n, steps, variant, 1, lanes)
            one = row["orbit_steps_per_s"] if one is None else one
            row["vs_one_lane"] = row["orbit_steps_per_s"] / one
            rows.append(row)
    return rows


def system_batch(name: str, n: int):
    """n orbits of a shipped system for its kernel rate, with its step: the paper's metric on the
    Fig. 6a orbits (sigma = 4); Reissner-Nordstrom at its default parameters, r0 over [12, 60]
    (sigma = 4); Henon-Heiles on its section at E = 1/8 (y over [-0.3, 0.5], p_y = 0, step 0.05)."""
    if name == "reissner-nordstrom":
        from ..systems import reissner_nordstrom
        params = np.tile(np.array(reissner_nordstrom.SYSTEM.defaults), (n, 1))
        state, ok = reissner_nordstrom.initial_states(params, np.linspace(12.0, 60.0, n))
        return state, params, np.where(ok, 0, int(Status.FORBIDDEN)).astype(np.int32), SIGMA
    if name == "henon-heiles":
        from ..systems import henon_heiles
        state, _ = henon_heiles.start_on_section(np.linspace(-0.3, 0.5, n), 0.0, 0.125)
        return state, np.full((n, 1), 0.125), np.zeros(n, np.int32), 0.05
    state, params, status = fig6a_batch(n)
    return state, params, status, SIGMA


def system_rates(steps: int, n: int = 64) -> list[dict]:
    """The plain S4 kernel rate of each shipped system on one thread, at 1 lane and the default
    lanes (|H - E| checked at the end of each launch only, as ``time_kernel``)."""
    from ..system.contract import SHIPPED

    runtime.ensure("cpu", 1)
    rows = []
    for name in SHIPPED:
        state, params, status, step = system_batch(name, n)
        for lanes in sorted({1, runtime.default_lanes("cpu", n)}):
            opts = dict(threads=1, lanes=lanes, system=name)
            propagate(state, params, step, 10, dj_stride=10, **opts)  # compile
            res = propagate(state, params, step, steps, dj_stride=steps, status=status, **opts)
            rows.append({"system": name, "lanes": lanes, "orbits": n, "steps": steps,
                         "orbit_steps_per_s": int(res.steps.sum()) / res.wall_s})
    return rows


def format_systems(rows: list[dict]) -> list[str]:
    lines = [f"systems: the plain S4 step, one thread, {rows[0]['orbits']} orbits",
             f"{'system':24} {'lanes':>5} {'orbit-steps/s':>14}"]
    lines += [f"{r['system']:24} {r['lanes']:5d} {r['orbit_steps_per_s']:14.4e}" for r in rows]
    return lines


def format_lanes(rows: list[dict]) -> list[str]:
    lines = [f"lane sweep (one thread, {rows[0]['orbits']} orbits; default lanes = {runtime.default_lanes()}):",
             f"{'variant':18} {'lanes':>5} {'orbit-steps/s':>14} {'vs 1 lane':>9}"]
    for r in rows:
        lines.append(f"{r['variant']:18} {r['lanes']:5d} {r['orbit_steps_per_s']:14.4e} {r['vs_one_lane']:8.2f}x")
    return lines


def scan_efficiency(spec_name: str = "fig06a", preset: str = "full", threads: int | None = None) -> dict:
    """An end-to-end scan (spec, preset) into a temporary folder: the share of its wall time
    spent in the kernels."""
    spec = load_spec(find_spec(spec_name), preset)
    with tempfile.TemporaryDirectory() as tmp:
        out = run_scan(spec, tmp, threads=threads, show_progress=False)
    return {"spec": f"{spec_name} --preset {preset}", "orbits": out.orbits, "wall_s": out.wall_s,
            "kernel_s": out.kernel_s, "kernel_share": out.kernel_s / out.wall_s}
