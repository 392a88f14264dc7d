"""The C baseline (``bench --baseline SCRIPT``): a single-thread C script run once, the JSON line
it prints last parsed (its three one-thread rates: literal, fused and SIMD literal S4), and our
one-thread rates as ratios of each of them (None, "n/a", where it has no such figure).
"""
from __future__ import annotations

import json
import subprocess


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
