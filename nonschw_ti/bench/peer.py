"""Ours against a peer (``bench --peer heyoka``): the fig06a quick points with our scan (S4,
sigma = 4, the spec as it is; and alpha = 3/2, sigma = 0.04 to tau = 2e6) and with heyoka's
two-particle FLI (``bench.heyoka``) at each tolerance: wall times, max |H + 1/2|, the differing
readings and the ratio ours (alpha = 3/2) / heyoka (tol 1e-12) against its target. Also the
fig06a alpha = 3/2 spec itself (``fig06a_alpha_spec``, ``fig06a_alpha_text``), which
``bench.startup`` runs as a fresh scan.
"""
from __future__ import annotations

import dataclasses
import re
import time

import numpy as np

from ..engine import runtime
from ..indicators import classify
from ..scan import compute_tile, find_spec, load_spec, parse_spec
from .accuracy import BORDERLINE
from .heyoka import PEERS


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
    from . import heyoka as ph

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
