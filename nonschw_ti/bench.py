"""Benchmark: S4 orbit-steps per second of the batch kernels on the Fig. 6a orbits (sigma = 4).

Variants: the literal seven-operator product, the fused one, and the two FLI methods (a
neighbour orbit, or the exact tangent map), on one thread and on all threads, for several
batch sizes; and the NumPy reference. The kernels run with |H + 1/2|
checked only at the end of each launch (plain stepping, as a C loop would).
"""
from __future__ import annotations

import platform
import time

import numpy as np

from . import __version__, physics, reference, runtime
from .api import propagate
from .physics import Params

FIG6A = Params(E=0.9915, L=4.0, Q=8e-4, k0=1e-4, k1=1e-2, k2=0.1, k3=1.0)
SIGMA = 4.0


def _machine() -> dict:
    model = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith("model name"):
                    model = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    return {"cpu": model, "cores": runtime.default_threads(), "python": platform.python_version(),
            "system": platform.system()}


def fig6a_batch(n: int):
    """n orbits of Fig. 6a, r0 = 70, Q spread over [5e-4, 1.2e-3] (as the C baseline)."""
    q = 5e-4 + 7e-4 * np.arange(n) / max(n - 1, 1)
    params = np.tile(FIG6A.as_row(), (n, 1))
    params[:, 2] = q
    state, status = physics.initial_states(params, 70.0)
    return state, params, status


#: (name, fused, indicator) of the timed variants; the FLI variants use the literal product.
VARIANTS = (("literal", False, None), ("fused", True, None),
            ("fli-two-particle", False, "two-particle"), ("fli-tangent", False, "tangent"))


def _time_kernel(n: int, steps: int, variant: tuple, threads: int) -> dict:
    name, fused, indicator = variant
    state, params, status = fig6a_batch(n)
    opts = dict(fused=fused, indicator=indicator, threads=threads)
    propagate(state, params, SIGMA, 10, dj_stride=10, **opts)  # compile
    c0 = time.process_time()
    res = propagate(state, params, SIGMA, steps, dj_stride=steps, status=status, **opts)
    cpu = time.process_time() - c0
    done = int(res.steps.sum())
    return {"variant": name, "threads": threads, "orbits": n, "steps": steps,
            "orbit_steps_per_s": done / res.wall_s, "cpu_per_wall": cpu / res.wall_s, "wall_s": res.wall_s}


def run_bench(orbits=(2, 64, 4096), steps: int = 40000, threads: int | None = None, numpy_steps: int = 200) -> dict:
    all_threads = runtime.default_threads() if threads is None else int(threads)
    rows = []
    for t in sorted({1, all_threads}):
        runtime.ensure("cpu", t)
        for n in orbits:
            n_steps = max(100, steps * 64 // max(n, 1))  # the same work for every batch size
            for variant in VARIANTS:
                rows.append(_time_kernel(n, n_steps, variant, t))
    state, params, _ = fig6a_batch(64)
    t0 = time.perf_counter()
    reference.propagate(state, params, SIGMA, numpy_steps)
    np_rate = 64 * numpy_steps / (time.perf_counter() - t0)
    single = {(r["variant"], r["orbits"]): r["orbit_steps_per_s"] for r in rows if r["threads"] == 1}
    for r in rows:
        r["scaling"] = r["orbit_steps_per_s"] / (r["threads"] * single[(r["variant"], r["orbits"])])
        plain = next(q for q in rows if (q["variant"], q["threads"], q["orbits"]) == ("literal", r["threads"], r["orbits"]))
        r["cost_vs_literal"] = plain["orbit_steps_per_s"] / r["orbit_steps_per_s"]
    import taichi

    return {"version": __version__, "taichi": ".".join(map(str, taichi.__version__)), "numpy": np.__version__,
            "machine": _machine(), "scheme": "S4", "sigma": SIGMA, "kernels": rows,
            "numpy_reference": {"orbits": 64, "steps": numpy_steps, "orbit_steps_per_s": np_rate}}


def format_table(result: dict) -> str:
    m = result["machine"]
    lines = [f"nonschw-ti {result['version']} bench: S4, sigma = {result['sigma']:g}, Fig. 6a orbits (r0 = 70)",
             f"machine: {m['cpu']}, {m['cores']} cores; taichi {result['taichi']}, numpy {result['numpy']}",
             "", f"{'variant':16} {'threads':>7} {'orbits':>7} {'steps':>8} {'orbit-steps/s':>14} {'cpu/wall':>9} "
             f"{'scaling':>8} {'cost':>6}"]
    for r in result["kernels"]:
        lines.append(f"{r['variant']:16} {r['threads']:7d} {r['orbits']:7d} {r['steps']:8d} "
                     f"{r['orbit_steps_per_s']:14.4e} {r['cpu_per_wall']:9.2f} {r['scaling']:8.2f} {r['cost_vs_literal']:6.2f}")
    npr = result["numpy_reference"]
    lines.append(f"{'numpy reference':16} {1:7d} {npr['orbits']:7d} {npr['steps']:8d} {npr['orbit_steps_per_s']:14.4e}")
    lines.append("scaling = rate / (threads x one-thread rate); cost = time per orbit-step / literal's")
    return "\n".join(lines)
