"""``run_bench``: the parts of ``nonschw-ti bench`` run in turn into one result (a dict: the
``--json`` output): the kernel rates on 1 and all threads with their scaling and cost, the NumPy
reference, the lane sweep and, as asked, the accuracy tables, the compile times, the C baseline
and the peer; then the targets (``bench.report``).
"""
from __future__ import annotations

import time

import numpy as np

from .._taichi import TAICHI_VERSION
from .._version import __version__
from ..engine import runtime
from ..systems.deformed_schwarzschild import reference
from .accuracy import accuracy_table, alpha_accuracy_table, alpha_scan_comparison, fli_cost_table
from .baseline import c_baseline, c_ratio_table
from .compile import compile_table
from .peer import peer_comparison
from .rates import SIGMA, VARIANTS, fig6a_batch, lane_sweep, scan_efficiency, system_rates, time_kernel
from .report import machine, targets


def run_bench(orbits=(2, 64, 4096), steps: int = 40000, threads: int | None = None, numpy_steps: int = 200,
              extended: bool = True, baseline: str | None = None, peer: str | None = None,
              peer_until: float | None = None, peer_chunk: float | None = None,
              compile_times: bool | None = None) -> dict:
    """All the bench parts; ``compile_times`` defaults to ``extended``; ``peer`` ("heyoka")
    adds the peer comparison (``peer_until``: its end time in w, default the spec's 2e6;
    ``peer_chunk``: w between its distance checks, default ``bench.heyoka.CHUNK_W``)."""
    all_threads = runtime.default_threads() if threads is None else int(threads)
    rows = []
    for t in sorted({1, all_threads}):
        runtime.ensure("cpu", t)
        for n in orbits:
            n_steps = max(100, steps * 64 // max(n, 1))  # the same work for every batch size
            for variant in VARIANTS:
                rows.append(time_kernel(n, n_steps, variant, t))
    state, params, _ = fig6a_batch(64)
    t0 = time.perf_counter()
    reference.propagate(state, params, SIGMA, numpy_steps)
    np_rate = 64 * numpy_steps / (time.perf_counter() - t0)
    single = {(r["variant"], r["orbits"]): r["orbit_steps_per_s"] for r in rows if r["threads"] == 1}
    for r in rows:
        r["scaling"] = r["orbit_steps_per_s"] / (r["threads"] * single[(r["variant"], r["orbits"])])
        plain = next(q for q in rows if (q["variant"], q["threads"], q["orbits"]) == ("literal", r["threads"], r["orbits"]))
        r["cost_vs_literal"] = plain["orbit_steps_per_s"] / r["orbit_steps_per_s"]
    extra = {"lanes": lane_sweep(max(100, steps // 4), VARIANTS if extended else (VARIANTS[0], VARIANTS[2])),
             "systems": system_rates(max(100, steps // 4))}
    if extended:
        runtime.ensure("cpu", all_threads)
        extra["accuracy"] = accuracy_table(threads=all_threads)
        extra["fli_cost"] = fli_cost_table(threads=all_threads)
        extra["scan_efficiency"] = scan_efficiency(threads=all_threads)
        extra["alpha_accuracy"] = alpha_accuracy_table(threads=all_threads)
        extra["alpha_scan"] = [alpha_scan_comparison(step=s, threads=all_threads) for s in (0.04, 0.08)]
    if extended if compile_times is None else compile_times:
        extra["compile"] = compile_table()
    if baseline:
        extra["c_baseline"] = c_baseline(baseline)
        n_ref = 64 if 64 in orbits else max(orbits)
        ours = {v: single[(v, n_ref)] for v in ("literal", "fused")}
        extra["c_ratios"] = c_ratio_table(ours, extra["c_baseline"], n_ref)
        extra["c_ratio"] = {v: extra["c_ratios"][v]["literal"] for v in ours}  # (the older key: / C literal)
    if peer:
        runtime.ensure("cpu", all_threads)
        extra["peer"] = peer_comparison(peer, threads=all_threads, until=peer_until, chunk_w=peer_chunk)
    result = {"version": __version__, "taichi": TAICHI_VERSION, "numpy": np.__version__,
              "machine": machine(), "scheme": "S4", "sigma": SIGMA, "default_lanes": runtime.default_lanes(),
              "kernels": rows, "numpy_reference": {"orbits": 64, "steps": numpy_steps, "orbit_steps_per_s": np_rate},
              **extra}
    result["targets"] = targets(result)
    return result
