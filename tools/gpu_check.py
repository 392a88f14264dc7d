"""One-shot check of a GPU machine: CUDA kernels against the CPU, FLI classification, speed.

    python -m tools.gpu_check [--json]

1. the S4 kernel on CUDA against the CPU for 64 Fig. 6a orbits (sigma = 4, w = 1e3):
   max relative difference of the states (required <= 1e-10);
2. the fig06a quick scan's FLI classification on CUDA equals the CPU's (29 orbits, w = 2e6);
3. CUDA orbit-steps/s of the literal, fused and FLI kernels for 4096 and 65536 orbits.
Exit 0 when 1 and 2 pass, 1 when they do not, 2 when there is no CUDA device.
"""
from __future__ import annotations

import argparse
import json
import sys
import time

import numpy as np

from nonschw_ti import NonschwError, classify, propagate
from nonschw_ti.bench.rates import SIGMA, fig6a_batch
from nonschw_ti.engine import runtime
from nonschw_ti.scan import compute_tile, find_spec, load_spec


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m tools.gpu_check")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args(argv)

    report: dict = {}
    y, p, st = fig6a_batch(64)
    cpu = propagate(y, p, SIGMA, 250, arch="cpu", status=st)
    try:
        gpu = propagate(y, p, SIGMA, 250, arch="cuda", status=st)
    except NonschwError as exc:
        print(f"gpu_check: {exc}", file=sys.stderr)
        return 2
    rel = np.max(np.abs(gpu.state - cpu.state) / np.maximum(np.abs(cpu.state), 1e-300))
    report["kernel_vs_cpu_max_rel"] = float(rel)
    report["kernel_vs_cpu_ok"] = bool(rel <= 1e-10 and np.array_equal(gpu.status, cpu.status))

    spec = load_spec(find_spec("fig06a"), "quick")
    orbits = np.arange(spec.n_orbits)
    runtime.ensure("cpu")
    c_out = compute_tile(spec, orbits, arch="cpu")
    g_out = compute_tile(spec, orbits, arch="cuda")
    c_cls, g_cls = classify(c_out["fli"]), classify(g_out["fli"])
    report["fig06a_quick_classification_equal"] = bool(np.array_equal(c_cls, g_cls))
    report["fig06a_quick_differ"] = int(np.sum(c_cls != g_cls))

    rates = []
    for n in (4096, 65536):
        y, p, st = fig6a_batch(n)
        for name, fused, indicator in (("literal", False, None), ("fused", True, None),
                                       ("fli-two-particle", False, "two-particle"), ("fli-tangent", False, "tangent")):
            steps = 2000
            propagate(y, p, SIGMA, 5, arch="cuda", fused=fused, indicator=indicator, dj_stride=5)
            t0 = time.perf_counter()
            res = propagate(y, p, SIGMA, steps, arch="cuda", fused=fused, indicator=indicator, dj_stride=steps,
                            status=st)
            wall = time.perf_counter() - t0
            rates.append({"variant": name, "orbits": n, "orbit_steps_per_s": float(res.steps.sum() / wall)})
    report["cuda_rates"] = rates
    ok = report["kernel_vs_cpu_ok"] and report["fig06a_quick_classification_equal"]
    if args.json:
        print(json.dumps(report))
    else:
        print(f"CUDA vs CPU, 64 orbits to w = 1e3: max rel {report['kernel_vs_cpu_max_rel']:.2e} "
              f"({'ok' if report['kernel_vs_cpu_ok'] else 'FAIL'}, need <= 1e-10)")
        print(f"fig06a quick classification equal: {report['fig06a_quick_classification_equal']} "
              f"({report['fig06a_quick_differ']} differ)")
        for r in rates:
            print(f"  {r['variant']:16} {r['orbits']:6d} orbits  {r['orbit_steps_per_s']:.3e} orbit-steps/s")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
