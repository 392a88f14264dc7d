"""Accuracy bought at each cost: max |H + 1/2| and wall time per scheme and step on Fig. 1's
orbits r0 = 15 and 50 (``accuracy_table``; beyond the paper, with d tau = (1 + h) r^alpha dw at
alpha = 0, 1 and 3/2: ``alpha_accuracy_table``); the fig06a quick scan's FLI classification with
each candidate (scheme, step) against S4 at sigma = 4 (``fli_cost_table``); and that scan at the
paper's alpha = 0 against alpha = 3/2 (``alpha_scan_comparison``).
"""
from __future__ import annotations

import dataclasses
import time

import numpy as np

from ..api import integrate, propagate
from ..indicators import classify
from ..integrators.schemes import SCHEMES
from ..scan import compute_tile, find_spec, load_spec
from ..systems.deformed_schwarzschild import Params, initial_states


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
