"""Benchmark: S4 orbit-steps per second of the batch kernels on the Fig. 6a orbits (sigma = 4).

Variants: the literal seven-operator product, the fused one, and the two FLI methods (a
neighbour orbit, or the exact tangent map), on one thread and on all threads, for several
batch sizes; and the NumPy reference. The kernels run with |H + 1/2|
checked only at the end of each launch (plain stepping, as a C loop would).
"""
from __future__ import annotations

import dataclasses
import json
import platform
import subprocess
import tempfile
import time

import numpy as np

from ._taichi import TAICHI_VERSION
from ._version import __version__
from .api import integrate, propagate
from .engine import runtime
from .indicators import classify
from .integrators import reference
from .integrators.schemes import SCHEMES
from .scan import compute_tile, find_spec, load_spec, run_scan
from .system import Params, initial_states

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
    state, status = initial_states(params, 70.0)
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


def run_bench(orbits=(2, 64, 4096), steps: int = 40000, threads: int | None = None, numpy_steps: int = 200,
              extended: bool = True, baseline: str | None = None) -> dict:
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
    extra = {}
    if extended:
        runtime.ensure("cpu", all_threads)
        extra["accuracy"] = accuracy_table(threads=all_threads)
        extra["fli_cost"] = fli_cost_table(threads=all_threads)
        extra["scan_efficiency"] = scan_efficiency(threads=all_threads)
        extra["alpha_accuracy"] = alpha_accuracy_table(threads=all_threads)
        extra["alpha_scan"] = [alpha_scan_comparison(step=s, threads=all_threads) for s in (0.04, 0.08)]
    if baseline:
        extra["c_baseline"] = c_baseline(baseline)
        lit1 = single[("literal", 64)]
        fus1 = single[("fused", 64)]
        c_lit = extra["c_baseline"]["literal_s4_orbit_steps_per_s"]
        extra["c_ratio"] = {"literal": lit1 / c_lit, "fused": fus1 / c_lit}
    return {"version": __version__, "taichi": TAICHI_VERSION, "numpy": np.__version__,
            "machine": _machine(), "scheme": "S4", "sigma": SIGMA, "kernels": rows,
            "numpy_reference": {"orbits": 64, "steps": numpy_steps, "orbit_steps_per_s": np_rate}, **extra}


def c_baseline(script: str) -> dict:
    """Run the single-thread C baseline script (e.g. ../shared/bench/run.sh) and parse its JSON line."""
    out = subprocess.run(["sh", script], capture_output=True, text=True, timeout=600)
    if out.returncode != 0:
        raise RuntimeError(f"{script} failed: {out.stderr.strip()[:200]}")
    return json.loads(out.stdout.strip().splitlines()[-1])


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
    if "c_baseline" in result:
        c = result["c_baseline"]
        lines += ["", f"C baseline (one thread): literal {c['literal_s4_orbit_steps_per_s']:.4e}, fused "
                      f"{c['fused_s4_orbit_steps_per_s']:.4e} orbit-steps/s; kernel per thread / C literal: "
                      f"literal {result['c_ratio']['literal']:.2f}x, fused {result['c_ratio']['fused']:.2f}x"]
    if "accuracy" in result:
        lines += ["", "accuracy vs cost: Fig. 1's orbits r0 = 15 and 50 to w = 1e6",
                  f"{'scheme':12} {'step':>5} {'steps':>8} {'max dJ r0=15':>13} {'max dJ r0=50':>13} {'wall s':>7}"]
        for r in result["accuracy"]:
            lines.append(f"{r['scheme']:12} {r['step']:5g} {r['steps']:8d} {r['max_dJ_r15']:13.3e} "
                         f"{r['max_dJ_r50']:13.3e} {r['wall_s']:7.3f}")
    if "fli_cost" in result:
        f = result["fli_cost"]
        lines += ["", f"FLI classification of {f['spec']} ({f['orbits']} orbits) against S4, step 4",
                  f"{'scheme':12} {'step':>5} {'wall s':>7} {'chaotic':>8} {'differ':>7}"]
        for r in f["rows"]:
            lines.append(f"{r['scheme']:12} {r['step']:5g} {r['wall_s']:7.2f} {r['chaotic']:8d} {r['differ']:7d}")
        b = f["cheapest"]
        lines.append(f"cheapest agreeing with S4, step 4: {b['scheme']}, step {b['step']:g} ({b['wall_s']:.2f} s)")
    if "scan_efficiency" in result:
        e = result["scan_efficiency"]
        lines += ["", f"end-to-end scan {e['spec']}: {e['orbits']} orbits, {e['wall_s']:.1f} s wall, "
                      f"{100 * e['kernel_share']:.1f}% in kernels"]
    if "alpha_accuracy" in result:
        lines += ["", "beyond the paper: d tau = (1+h) r^alpha dw, Fig. 1's orbits to proper time 1e6",
                  f"{'alpha':>5} {'scheme':12} {'step':>6} {'steps r15':>9} {'steps r50':>9} {'max dJ r15':>11} "
                  f"{'max dJ r50':>11} {'wall s':>7}"]
        for r in result["alpha_accuracy"]:
            lines.append(f"{r['alpha']:5g} {r['scheme']:12} {r['step']:6g} {r['steps_r15']:9d} {r['steps_r50']:9d} "
                         f"{r['max_dJ_r15']:11.3e} {r['max_dJ_r50']:11.3e} {r['wall_s']:7.3f}")
    for a in result.get("alpha_scan", []):
        lines += ["", f"fig06a quick ({a['orbits']} orbits), two-particle FLI to tau = 2e6: alpha = 0, step 4: "
                      f"{a['wall_alpha0_s']:.2f} s, {a['steps_alpha0']} steps, max dJ {a['max_dJ_alpha0']:.2e}; "
                      f"alpha = {a['alpha']:g}, step {a['step']:g}: {a['wall_alpha_s']:.2f} s, {a['steps_alpha']} steps, "
                      f"max dJ {a['max_dJ_alpha']:.2e}; cost ratio {a['cost_ratio']:.2f}x",
                  f"classification differs at {len(a['differ'])} points ({a['differ_outside_borderline']} outside the "
                  f"{a['n_borderline']} borderline ones, |FLI - threshold| < {BORDERLINE:g} at alpha = 0)"]
        for d in a["differ"]:
            lines.append(f"  Q = {d['Q']:.6g}: FLI {d['fli_alpha0']:.2f} (alpha 0) vs {d['fli_alpha']:.2f}"
                         f"{' (borderline)' if d['borderline'] else ''}")
    return "\n".join(lines)


#: steps tried per scheme in the accuracy-vs-cost table
ACCURACY_STEPS = {"S2": (1.0, 2.0, 4.0), "S4": (1.0, 2.0, 4.0, 8.0), "S4-Suzuki": (2.0, 4.0, 8.0),
                  "S6-Yoshida": (4.0, 8.0, 16.0), "S6-KahanLi": (4.0, 8.0, 16.0), "S8-KahanLi": (8.0, 16.0)}
#: (scheme, step) candidates for the FLI classification of the fig06a quick scan
FLI_CANDIDATES = (("S4", 4.0), ("S4", 8.0), ("S2", 2.0), ("S2", 4.0), ("S4-Suzuki", 8.0), ("S6-Yoshida", 8.0),
                  ("S6-KahanLi", 8.0), ("S6-KahanLi", 16.0), ("S8-KahanLi", 16.0))


def accuracy_table(until: float = 1e6, threads: int | None = None) -> list[dict]:
    """max |H + 1/2| to w = until and wall time, per scheme and step, on Fig. 1's two orbits."""
    fig1 = Params()
    state, status = initial_states(np.tile(fig1.as_row(), (2, 1)), [15.0, 50.0])
    rows = []
    for name in SCHEMES:
        for step in ACCURACY_STEPS.get(name, (4.0,)):
            n = int(round(until / step))
            propagate(state, fig1.as_row(), step, 10, scheme=name, threads=threads)  # compile
            res = propagate(state, fig1.as_row(), step, n, scheme=name, threads=threads, status=status)
            rows.append({"scheme": name, "step": step, "steps": n, "max_dJ_r15": float(res.max_dJ[0]),
                         "max_dJ_r50": float(res.max_dJ[1]), "status": res.status_labels, "wall_s": res.wall_s})
    return rows


def fli_cost_table(threads: int | None = None) -> dict:
    """The fig06a quick scan's classification with each candidate (scheme, step), against
    S4 at sigma = 4: agreement, wall time, and the cheapest candidate that agrees everywhere."""
    spec = load_spec(find_spec("fig06a"), "quick")
    orbits = np.arange(spec.n_orbits)
    rows, base = [], None
    for scheme, step in FLI_CANDIDATES:
        s = dataclasses.replace(spec, scheme=scheme, step=step)
        compute_tile(dataclasses.replace(s, until=10 * step), orbits[:2], threads=threads)  # compile
        t0 = time.perf_counter()
        out = compute_tile(s, orbits, threads=threads)
        wall = time.perf_counter() - t0
        cls = classify(out["fli"], spec.threshold)
        if base is None:
            base = cls
        rows.append({"scheme": scheme, "step": step, "wall_s": wall, "differ": int(np.sum(cls != base)),
                     "chaotic": int(np.sum(cls == "chaotic"))})
    agreeing = [r for r in rows if r["differ"] == 0]
    best = min(agreeing, key=lambda r: r["wall_s"])
    return {"spec": "fig06a --preset quick", "orbits": int(spec.n_orbits), "rows": rows, "cheapest": best}


def scan_efficiency(spec_name: str = "fig06a", preset: str = "full", threads: int | None = None) -> dict:
    """An end-to-end scan (spec, preset) into a temporary folder: the share of its wall time
    spent in the kernels."""
    spec = load_spec(find_spec(spec_name), preset)
    with tempfile.TemporaryDirectory() as tmp:
        out = run_scan(spec, tmp, threads=threads, show_progress=False)
    return {"spec": f"{spec_name} --preset {preset}", "orbits": out.orbits, "wall_s": out.wall_s,
            "kernel_s": out.kernel_s, "kernel_share": out.kernel_s / out.wall_s}


#: step factor per alpha relative to the alpha = 0 steps of ACCURACY_STEPS (d tau ~ sigma r^alpha)
ALPHA_STEP_FACTOR = {0.0: 1.0, 1.0: 0.1, 1.5: 0.01}
#: |FLI - threshold| below this (in the alpha = 0 run) declares an orbit borderline
BORDERLINE = 1.0


def alpha_accuracy_table(until_tau: float = 1e6, threads: int | None = None) -> list[dict]:
    """max |H + 1/2| and wall time to proper time until_tau on Fig. 1's orbits r0 = 15 and 50,
    for alpha in {0, 1, 3/2} x every scheme x steps."""
    rows = []
    for alpha, factor in ALPHA_STEP_FACTOR.items():
        for name in SCHEMES:
            for base in ACCURACY_STEPS.get(name, (4.0,)):
                step = base * factor
                integrate(Params(), r0=[15.0, 50.0], scheme=name, step=step, until_tau=10 * step, alpha=alpha,
                          threads=threads)  # compile
                res = integrate(Params(), r0=[15.0, 50.0], scheme=name, step=step, until_tau=until_tau,
                                alpha=alpha, threads=threads)
                rows.append({"alpha": alpha, "scheme": name, "step": step, "steps_r15": int(res.steps[0]),
                             "steps_r50": int(res.steps[1]), "max_dJ_r15": float(res.max_dJ[0]),
                             "max_dJ_r50": float(res.max_dJ[1]), "status": res.status_labels, "wall_s": res.wall_s})
    return rows


def alpha_scan_comparison(step: float = 0.04, alpha: float = 1.5, threads: int | None = None) -> dict:
    """The fig06a quick scan at the paper's alpha = 0 (sigma = 4, w = 2e6) against alpha = 3/2
    (sigma = 0.04, until proper time 2e6): classifications, borderline orbits, cost ratio."""
    paper = load_spec(find_spec("fig06a"), "quick")
    sund = dataclasses.replace(paper, alpha=alpha, step=step, until=None, until_tau=2e6)
    orbits = np.arange(paper.n_orbits)
    out = {}
    for label, spec in (("alpha0", paper), ("alpha", sund)):
        compute_tile(dataclasses.replace(spec, until=None, until_tau=40 * abs(spec.step) * 70**spec.alpha),
                     orbits[:2], threads=threads)  # compile
        t0 = time.perf_counter()
        res = compute_tile(spec, orbits, threads=threads)
        out[label] = (res, time.perf_counter() - t0)
    (a, wa), (b, wb) = out["alpha0"], out["alpha"]
    ca, cb = classify(a["fli"], paper.threshold), classify(b["fli"], paper.threshold)
    borderline = np.abs(a["fli"] - paper.threshold) < BORDERLINE
    differ = np.flatnonzero(ca != cb)
    q = np.asarray(paper.axes[0].values)
    return {"orbits": int(paper.n_orbits), "alpha": alpha, "step": step,
            "wall_alpha0_s": wa, "wall_alpha_s": wb, "cost_ratio": wa / wb,
            "steps_alpha0": int(a["steps"].sum()), "steps_alpha": int(b["steps"].sum()),
            "max_dJ_alpha0": float(np.nanmax(a["max_dj"])), "max_dJ_alpha": float(np.nanmax(b["max_dj"])),
            "differ": [{"Q": float(q[i]), "fli_alpha0": float(a["fli"][i]), "fli_alpha": float(b["fli"][i]),
                        "borderline": bool(borderline[i])} for i in differ],
            "n_borderline": int(borderline.sum()),
            "differ_outside_borderline": int(np.sum(~borderline[differ]))}
