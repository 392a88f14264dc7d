"""Benchmark: S4 orbit-steps per second of the batch kernels on the Fig. 6a orbits (sigma = 4).

Variants: the literal seven-operator product, the fused one, and the two FLI methods (a
neighbour orbit, or the exact tangent map), on one thread and on all threads, for several
batch sizes; and the NumPy reference. The kernels run with |H + 1/2|
checked only at the end of each launch (plain stepping, as a C loop would).
"""
from __future__ import annotations

import dataclasses
import json
import os
import pathlib
import platform
import re
import subprocess
import sys
import tempfile
import time

import numpy as np

from ._taichi import TAICHI_VERSION
from ._version import __version__
from .api import integrate, propagate
from .engine import runtime
from .indicators import carrier, classify
from .integrators import reference
from .integrators.schemes import SCHEMES
from .peer_heyoka import PEERS
from .scan import compute_tile, find_spec, load_spec, parse_spec, run_scan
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
            ("fli-two-particle", False, "two-particle"), ("fli-tangent", False, "tangent"), ("sali", False, "sali"),
            ("gali", False, "gali"), ("spectrum", False, "spectrum"))


def _time_kernel(n: int, steps: int, variant: tuple, threads: int, lanes: int | None = None) -> dict:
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
            row = _time_kernel(n, steps, variant, 1, lanes)
            one = row["orbit_steps_per_s"] if one is None else one
            row["vs_one_lane"] = row["orbit_steps_per_s"] / one
            rows.append(row)
    return rows


def format_lanes(rows: list[dict]) -> list[str]:
    lines = [f"lane sweep (one thread, {rows[0]['orbits']} orbits; default lanes = {runtime.default_lanes()}):",
             f"{'variant':18} {'lanes':>5} {'orbit-steps/s':>14} {'vs 1 lane':>9}"]
    for r in rows:
        lines.append(f"{r['variant']:18} {r['lanes']:5d} {r['orbit_steps_per_s']:14.4e} {r['vs_one_lane']:8.2f}x")
    return lines


def targets(result: dict) -> list[dict]:
    """The speed targets of the lanes work, each {"target", "value", "met"} (None where not measured)."""
    rows = {(r["variant"], r["threads"], r["orbits"]): r for r in result["kernels"]}
    out = []
    one = rows.get(("literal", 1, 64))
    c = result.get("c_baseline") or {}
    if one is not None:
        for key, need, what in (("simd_literal_s4_orbit_steps_per_s", 0.75, "C SIMD literal"),
                                ("literal_s4_orbit_steps_per_s", 2.5, "scalar C literal")):
            theirs = c.get(key)
            value = one["orbit_steps_per_s"] / theirs if theirs else None
            out.append({"target": f"literal, 1 thread, 64 orbits >= {need}x {what}", "value": value,
                        "met": None if value is None else value >= need})
    tp = rows.get(("fli-two-particle", 1, 64))
    if tp is not None:
        out.append({"target": "two-particle FLI <= 2x the cost of plain literal", "value": tp["cost_vs_literal"],
                    "met": tp["cost_vs_literal"] <= 2.0})
    tangent = rows.get(("fli-tangent", 1, 64))
    for name, need in (("sali", None), ("gali", 2.5), ("spectrum", None)):
        r = rows.get((name, 1, 64))
        if r is not None and tangent is not None:  # (K deviation vectors sharing one Jacobian per sub-flow)
            value = r["cost_vs_literal"] / tangent["cost_vs_literal"]
            out.append({"target": f"{name} cost vs the tangent FLI" + (f" <= {need}x" if need else " (reported)"),
                        "value": value, "met": None if need is None else value <= need})
    one_lane = {r["variant"]: r for r in result.get("lanes") or () if r["lanes"] == 1}
    if "fli-tangent" in one_lane:  # (the lane sweep with every variant: the same ratios for one orbit a thread)
        for name in ("sali", "gali", "spectrum"):
            if name in one_lane:
                out.append({"target": f"{name} cost vs the tangent FLI at 1 lane (reported)", "met": None,
                            "value": one_lane["fli-tangent"]["orbit_steps_per_s"] / one_lane[name]["orbit_steps_per_s"]})
    for (name, threads, n), r in sorted(rows.items()):
        if name == "literal" and threads > 1 and n in (64, 4096):
            out.append({"target": f"scaling >= 0.9 at {n} orbits, {threads} threads", "value": r["scaling"],
                        "met": r["scaling"] >= 0.9})
    peer = result.get("peer") or {}
    ratio = peer.get("ratio_alpha_vs_heyoka") if isinstance(peer, dict) else None
    if ratio is not None:
        out.append({"target": "fig06a quick, alpha = 3/2, all cores <= 0.5x heyoka (tol 1e-12)", "value": ratio,
                    "met": ratio <= 0.5})
    return out


def format_targets(rows: list[dict]) -> list[str]:
    lines = ["targets:"]
    for r in rows:
        mark = "n/a" if r["met"] is None else ("met" if r["met"] else "NOT met")
        value = "n/a" if r["value"] is None else f"{r['value']:.2f}"
        lines.append(f"  {r['target']:62} {value:>7}  {mark}")
    return lines


def run_bench(orbits=(2, 64, 4096), steps: int = 40000, threads: int | None = None, numpy_steps: int = 200,
              extended: bool = True, baseline: str | None = None, peer: str | None = None,
              peer_until: float | None = None, peer_chunk: float | None = None,
              compile_times: bool | None = None) -> dict:
    """All the bench parts; ``compile_times`` defaults to ``extended``; ``peer`` ("heyoka")
    adds the peer comparison (``peer_until``: its end time in w, default the spec's 2e6;
    ``peer_chunk``: w between its distance checks, default ``peer_heyoka.CHUNK_W``)."""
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
    extra = {"lanes": lane_sweep(max(100, steps // 4), VARIANTS if extended else (VARIANTS[0], VARIANTS[2]))}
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
              "machine": _machine(), "scheme": "S4", "sigma": SIGMA, "default_lanes": runtime.default_lanes(),
              "kernels": rows, "numpy_reference": {"orbits": 64, "steps": numpy_steps, "orbit_steps_per_s": np_rate},
              **extra}
    result["targets"] = targets(result)
    return result


#: our name -> the C baseline's JSON key of each of its three one-thread rates
C_FIGURES = {"literal": "literal_s4_orbit_steps_per_s", "fused": "fused_s4_orbit_steps_per_s",
             "simd_literal": "simd_literal_s4_orbit_steps_per_s"}


def _ratio(ours: float, theirs) -> float | None:
    """ours / theirs, or None where the baseline has no such figure (null, missing, not > 0)."""
    if isinstance(theirs, bool) or not isinstance(theirs, (int, float)) or not theirs > 0:
        return None
    return ours / float(theirs)


def c_ratio_table(ours: dict, c: dict, orbits: int) -> dict:
    """{"orbits": orbits, VARIANT: {C figure: our one-thread rate / the C rate, or None}} for
    each of our variants in ``ours`` (orbit-steps/s) and each of the baseline's C_FIGURES."""
    return {"orbits": int(orbits), **{v: {name: _ratio(rate, c.get(key)) for name, key in C_FIGURES.items()}
                                      for v, rate in ours.items()}}


def c_baseline(script: str) -> dict:
    """Run a single-thread C baseline script and parse the JSON line it prints last."""
    out = subprocess.run(["sh", script], capture_output=True, text=True, timeout=600)
    if out.returncode != 0:
        raise RuntimeError(f"{script} failed: {out.stderr.strip()[:200]}")
    lines = out.stdout.strip().splitlines()
    try:
        c = json.loads(lines[-1])
    except (IndexError, json.JSONDecodeError):
        raise RuntimeError(f"{script} printed no JSON line last: {(lines or [''])[-1][:200]!r}") from None
    if not isinstance(c, dict):
        raise RuntimeError(f"{script}: its last line is not a JSON object")
    return c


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
        lines += [""] + format_c_ratios(result)
    if "lanes" in result:
        lines += [""] + format_lanes(result["lanes"])
    if result.get("targets"):
        lines += [""] + format_targets(result["targets"])
    if "compile" in result:
        lines += [""] + format_compile(result["compile"])
    if "peer" in result:
        lines += [""] + format_peer(result["peer"])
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
        compute_tile(dataclasses.replace(s, until=10 * step), orbits, threads=threads)  # compile (same lanes)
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
                     orbits, threads=threads)  # compile (all orbits: the same lane count as below)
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


def format_c_ratios(result: dict) -> list[str]:
    """The C baseline's three one-thread figures and ours / each of them (n/a where null)."""
    c, r = result["c_baseline"], result["c_ratios"]

    def fig(v):
        return "n/a" if _ratio(1.0, v) is None else f"{v:.4e}"

    def rat(v):
        return "n/a" if v is None else f"{v:.2f}x"

    lines = ["C baseline (one thread, orbit-steps/s): " + ", ".join(f"{name} {fig(c.get(key))}"
                                                                  for name, key in C_FIGURES.items()),
             f"our kernels per thread ({r['orbits']} orbits) / C:  {'C literal':>10} {'C fused':>10} {'C simd':>10}"]
    for v in (k for k in r if k != "orbits"):
        lines.append(f"  {v:46}" + "".join(f" {rat(r[v][k]):>10}" for k in C_FIGURES))
    return lines


# ----------------------------------------------------------------------------------------------
# Compile time: each kernel variant compiled in a fresh process, with an empty Taichi offline
# cache (cold), then again in another fresh process with the same cache folder (warm).

#: (name, propagate options) of the variants whose compile time is reported
COMPILE_VARIANTS = (("literal", {}), ("fused", {"fused": True}), ("fli-two-particle", {"indicator": "two-particle"}),
                    ("fli-tangent", {"indicator": "tangent"}), ("section", {"section": True}))
#: Taichi reads its offline cache folder from this variable (runtime.ensure passes no path)
CACHE_ENV = "TI_OFFLINE_CACHE_FILE_PATH"


def compile_probe(name: str) -> dict:
    """In this (fresh) process: ti.init, then the first 10-step launch of variant ``name`` (its
    compile, or its load from the offline cache) and a second one (the launch alone)."""
    from .indicators import Section

    opts = dict(dict(COMPILE_VARIANTS)[name])
    if opts.pop("section", False):
        opts["section"] = Section(capacity=64)
    t0 = time.perf_counter()
    runtime.ensure("cpu", 1)
    t1 = time.perf_counter()
    state, params, status = fig6a_batch(2)
    propagate(state, params, SIGMA, 10, status=status, **opts)
    t2 = time.perf_counter()
    propagate(state, params, SIGMA, 10, status=status, **opts)
    t3 = time.perf_counter()
    return {"variant": name, "init_s": t1 - t0, "first_call_s": t2 - t1, "second_call_s": t3 - t2,
            "compile_s": max(0.0, (t2 - t1) - (t3 - t2))}


def _probe_main(name: str) -> None:
    print(json.dumps(compile_probe(name)))


def cache_snapshot(folder) -> dict:
    """{relative path: (size, mtime_ns)} of every file under ``folder``."""
    root = pathlib.Path(folder)
    return {str(p.relative_to(root)): (p.stat().st_size, p.stat().st_mtime_ns)
            for p in sorted(root.rglob("*")) if p.is_file()}


def run_compile_probe(name: str, cache_dir, timeout: float = 600) -> dict:
    """``compile_probe(name)`` in a fresh Python process whose Taichi offline cache is ``cache_dir``."""
    env = dict(os.environ, **{CACHE_ENV: str(cache_dir)})
    code = "import sys; from nonschw_ti.bench import _probe_main; _probe_main(sys.argv[1])"
    t0 = time.perf_counter()
    out = subprocess.run([sys.executable, "-c", code, name], env=env, capture_output=True, text=True, timeout=timeout)
    if out.returncode != 0:
        raise RuntimeError(f"compile probe {name} failed: {out.stderr.strip()[-300:]}")
    res = json.loads(out.stdout.strip().splitlines()[-1])
    res["process_s"] = time.perf_counter() - t0
    return res


def compile_table(variants=None) -> list[dict]:
    """Per variant: cold compile (empty offline cache), warm (same cache, fresh process), the
    cache it wrote and whether the warm process wrote to it again (``recompiled_warm``)."""
    rows = []
    for name in variants or [v for v, _ in COMPILE_VARIANTS]:
        with tempfile.TemporaryDirectory(prefix="nonschw-ticache-") as tmp:
            cold = run_compile_probe(name, tmp)
            after_cold = cache_snapshot(tmp)
            warm = run_compile_probe(name, tmp)
            after_warm = cache_snapshot(tmp)
        rows.append({"variant": name, "cold_s": cold["compile_s"], "warm_s": warm["compile_s"],
                     "init_s": cold["init_s"], "launch_s": warm["second_call_s"],
                     "cold_process_s": cold["process_s"], "warm_process_s": warm["process_s"],
                     "cache_files": len(after_cold), "cache_bytes": int(sum(s for s, _ in after_cold.values())),
                     "recompiled_warm": after_warm != after_cold})
    return rows


def format_compile(rows: list[dict]) -> list[str]:
    lines = ["compile time per kernel variant (fresh process; cold: empty Taichi offline cache, warm: the same "
             "cache again)", f"{'variant':16} {'cold s':>7} {'warm s':>7} {'init s':>7} {'cache':>9} {'rewritten':>9}"]
    for r in rows:
        lines.append(f"{r['variant']:16} {r['cold_s']:7.2f} {r['warm_s']:7.2f} {r['init_s']:7.2f} "
                     f"{r['cache_bytes'] / 1e3:7.0f}kB {'yes' if r['recompiled_warm'] else 'no':>9}")
    return lines


# ----------------------------------------------------------------------------------------------
# A peer: heyoka's two-particle FLI on the fig06a quick points (nonschw_ti.peer_heyoka).

#: The time transformation and step the project uses beyond the paper (docs/beyond.md, the maps)
PEER_ALPHA, PEER_ALPHA_STEP = 1.5, 0.04
#: The issue's target for ours (alpha = 3/2) / heyoka (tol 1e-12), wall time
PEER_TARGET = 0.5


def fig06a_alpha_spec(alpha: float = PEER_ALPHA, step: float = PEER_ALPHA_STEP, preset: str | None = "quick"):
    """fig06a with ``[integrator] alpha = alpha, step = step`` and until -> until_tau (same 2e6)."""
    return parse_spec(fig06a_alpha_text(alpha, step), f"{find_spec('fig06a')} (alpha = {alpha:g}, step {step:g})", preset)


def fig06a_alpha_text(alpha: float = PEER_ALPHA, step: float = PEER_ALPHA_STEP) -> str:
    """The TOML text of ``fig06a_alpha_spec``: the shipped spec's text with its [integrator] table edited."""
    path = find_spec("fig06a")
    text = path.read_text()

    def edit(m):
        body = re.sub(r"(?m)^alpha\s*=.*\n", "", m.group(2))
        body = re.sub(r"(?m)^step\s*=.*$", f"step = {step!r}", body)
        body = re.sub(r"(?m)^until\s*=", "until_tau =", body)
        return f"{m.group(1)}alpha = {alpha!r}\n{body}"

    new, n = re.subn(r"(?ms)^(\[integrator\][ \t]*\n)(.*?)(?=^\[|\Z)", edit, text, count=1)
    if n != 1 or "until_tau" not in new:
        raise RuntimeError(f"{path}: cannot make the alpha = {alpha:g} variant of its [integrator] table")
    return new


def timed_scan(spec, threads: int | None = None) -> tuple[dict, float]:
    """compute_tile of every orbit of ``spec`` on ``threads`` threads, kernels compiled before
    (a run of a few steps of the same orbits, so of the same lane count): (result, wall seconds)."""
    orbits = np.arange(spec.n_orbits)
    if spec.until is not None:
        warm = dataclasses.replace(spec, until=10 * abs(spec.step))
    else:
        warm = dataclasses.replace(spec, until_tau=40 * abs(spec.step) * 70**spec.alpha)
    compute_tile(warm, orbits, threads=threads)  # (all orbits: the timed run's lane count)
    t0 = time.perf_counter()
    out = compute_tile(spec, orbits, threads=threads)
    return out, time.perf_counter() - t0


def compare_fli(ours, peer, threshold: float, q) -> dict:
    """The points whose reading (FLI >= threshold: chaotic) differs, and how many of them have
    both FLIs more than BORDERLINE away from the threshold."""
    ours, peer = np.asarray(ours, dtype=np.float64), np.asarray(peer, dtype=np.float64)
    differ = np.flatnonzero(classify(ours, threshold) != classify(peer, threshold))
    far = (np.abs(ours - threshold) > BORDERLINE) & (np.abs(peer - threshold) > BORDERLINE)
    return {"differ": [{"Q": float(q[i]), "fli_ours": float(ours[i]), "fli_peer": float(peer[i]),
                        "both_far": bool(far[i])} for i in differ],
            "n_differ": int(differ.size), "differ_both_far": int(far[differ].sum())}


def _nanmax(a) -> float:
    a = np.asarray(a, dtype=np.float64)
    return float(np.nanmax(a)) if np.isfinite(a).any() else float("nan")


def peer_comparison(peer: str = "heyoka", threads: int | None = None, until: float | None = None, tols=None,
                    chunk_w: float | None = None) -> dict:
    """The fig06a quick points with ours (S4, sigma = 4, the spec as it is) and heyoka at each
    tolerance (same initial states, neighbours, d0, pull-back rule and end w), and ours at
    alpha = 3/2, sigma = 0.04 to tau = 2e6: wall times, max |H + 1/2|, differing readings and the
    ratio ours (alpha = 3/2) / heyoka (tol 1e-12). {"installed": False, "line"} without heyoka."""
    from . import peer_heyoka as ph

    if peer not in PEERS:
        raise ValueError(f"unknown peer {peer!r}; allowed: {', '.join(PEERS)}")
    hy = ph.import_heyoka()
    if hy is None:
        return {"name": peer, "installed": False, "line": ph.not_installed_line()}
    threads = runtime.default_threads() if threads is None else int(threads)
    tols = tuple(tols or ph.TOLS)
    chunk_w = float(chunk_w or ph.CHUNK_W)
    spec = load_spec(find_spec("fig06a"), "quick")
    if until is not None:
        spec = dataclasses.replace(spec, until=float(until))
    q = np.asarray(spec.axes[0].values)
    ours, ours_wall = timed_scan(spec, threads)
    state, nb, params, ok = ph.fig06a_points(spec)
    runs = []
    for tol in tols:
        r = ph.two_particle_fli(state[ok], nb[ok], params[ok], d0=spec.d0, until=spec.until, tol=tol,
                                processes=threads, chunk_w=chunk_w)
        fli = np.full(spec.n_orbits, np.nan)
        max_dj = np.full(spec.n_orbits, np.nan)
        fli[ok], max_dj[ok] = r["fli"], r["max_dj"]
        runs.append({"tol": tol, "wall_s": r["wall_s"], "compile_cold_s": r["compile_cold_s"],
                     "compile_warm_s": r["compile_warm_s"], "cpu_s": r["cpu_s"], "steps": int(r["steps"].sum()),
                     "max_dJ": _nanmax(max_dj), "chaotic": int(np.sum(fli >= spec.threshold)),
                     "failed": int(np.sum(~r["ok"])), "ours_over_heyoka": ours_wall / r["wall_s"],
                     "fli": fli.tolist(), **compare_fli(ours["fli"], fli, spec.threshold, q),
                     "batch_size": r["batch_size"], "processes": r["processes"]})
    sund = fig06a_alpha_spec()
    if until is not None:
        sund = dataclasses.replace(sund, until_tau=float(until))
    alpha_out, alpha_wall = timed_scan(sund, threads)
    ref = min(runs, key=lambda r: r["tol"])
    return {
        "name": peer, "installed": True, "heyoka": hy.__version__, "spec": "fig06a --preset quick",
        "orbits": int(spec.n_orbits), "Q": q.tolist(), "until": spec.until, "d0": spec.d0,
        "threshold": spec.threshold, "processes": threads, "chunk_w": chunk_w,
        "batch_size": ref["batch_size"], "compact_mode": False,
        "ours": {"scheme": spec.scheme, "step": spec.step, "alpha": spec.alpha, "wall_s": ours_wall,
                 "steps": int(ours["steps"].sum()), "max_dJ": _nanmax(ours["max_dj"]),
                 "chaotic": int(np.sum(ours["fli"] >= spec.threshold)), "fli": ours["fli"].tolist()},
        "heyoka_runs": runs,
        "ours_alpha": {"scheme": sund.scheme, "step": sund.step, "alpha": sund.alpha, "until_tau": sund.until_tau,
                       "wall_s": alpha_wall, "steps": int(alpha_out["steps"].sum()),
                       "max_dJ": _nanmax(alpha_out["max_dj"]),
                       "chaotic": int(np.sum(alpha_out["fli"] >= spec.threshold)), "fli": alpha_out["fli"].tolist(),
                       "vs_heyoka": {"tol": ref["tol"], **compare_fli(alpha_out["fli"], ref["fli"], spec.threshold, q)}},
        "ratio_alpha_vs_heyoka": alpha_wall / ref["wall_s"], "ratio_tol": ref["tol"], "target_ratio": PEER_TARGET,
        "meets_target": bool(alpha_wall / ref["wall_s"] <= PEER_TARGET),
    }


def format_peer(p: dict) -> list[str]:
    if not p.get("installed"):
        return [p["line"]]
    o, a = p["ours"], p["ours_alpha"]
    lines = [f"peer heyoka {p['heyoka']}: two-particle FLI of {p['spec']} ({p['orbits']} orbits) to w = {p['until']:g}, "
             f"d0 = {p['d0']:g}, {p['processes']} processes x batch {p['batch_size']}, distance checked every "
             f"dw = {p['chunk_w']:g}",
             f"{'run':34} {'wall s':>7} {'max |H+1/2|':>12} {'chaotic':>8} {'differ':>7} {'far':>4} {'compile s':>14}",
             f"{'ours S4 sigma ' + format(o['step'], 'g'):34} {o['wall_s']:7.2f} {o['max_dJ']:12.3e} {o['chaotic']:8d}"]
    for r in p["heyoka_runs"]:
        lines.append(f"{'heyoka tol ' + format(r['tol'], 'g'):34} {r['wall_s']:7.2f} {r['max_dJ']:12.3e} "
                     f"{r['chaotic']:8d} {r['n_differ']:7d} {r['differ_both_far']:4d} "
                     f"{r['compile_cold_s']:6.2f}/{r['compile_warm_s']:.2f}")
    v = a["vs_heyoka"]
    lines.append(f"{'ours alpha ' + format(a['alpha'], 'g') + ' S4 sigma ' + format(a['step'], 'g') + ' (tau)':34} "
                 f"{a['wall_s']:7.2f} {a['max_dJ']:12.3e} {a['chaotic']:8d} {v['n_differ']:7d} {v['differ_both_far']:4d}")
    lines.append("differ: readings (FLI >= threshold) unlike ours at sigma 4 (the alpha row: unlike heyoka at tol "
                 f"{v['tol']:g}); far: of those, both FLIs more than {BORDERLINE:g} from the threshold; "
                 "compile: heyoka cold/warm (disk cache)")
    for r in p["heyoka_runs"]:
        for d in r["differ"]:
            lines.append(f"  tol {r['tol']:g}: Q = {d['Q']:.6g}: FLI ours {d['fli_ours']:.2f}, heyoka {d['fli_peer']:.2f}"
                         f"{'' if d['both_far'] else ' (borderline)'}")
    lines.append(f"ours (alpha {a['alpha']:g}) / heyoka (tol {p['ratio_tol']:g}): {p['ratio_alpha_vs_heyoka']:.2f}x "
                 f"wall (target <= {p['target_ratio']:g}: {'met' if p['meets_target'] else 'not met'}); ours (sigma "
                 f"{o['step']:g}) / heyoka: " + ", ".join(f"tol {r['tol']:g} {r['ours_over_heyoka']:.2f}x"
                                                       for r in p["heyoka_runs"]))
    return lines
