"""Why a claim does not reproduce as printed: the same window scanned again, one change at a time.

For a claim of ``paper.claims`` the window (the claimed value +- 10 % of the spec's scanned
span) is scanned with the shipped settings and then with one change each (``VARIANTS``):

- **convergence of the reading**: sigma/2, a sixth-order scheme (S6-KahanLi), the alpha = 3/2
  time transformation (sigma = 0.04, to tau = 2e6), the tangent-map FLI instead of two particles,
  and a five times longer run (w = 1e7); points where sigma and sigma/2 disagree are *borderline*
  (the claim is judged again with them left out); the shipped scan keeps its readings at
  w / 8, w / 4, w / 2 (``[convergence] checkpoints = 3``), so each row of it says which points of
  the window changed class in the last doubling (``Dataset.unsettled``);
- **a second, independent reading**: the reversibility error (REM, threshold 12) and SALI
  (threshold 1e-8), which share neither the FLI's d0 nor its pull-back;
- **nearby parameters a misprint could explain**: the other starting radii the paper uses
  (r0 = 10, 15, 30, 50, 70) where they are allowed over the whole window, E +- 0.0005, L +- 0.1;
- **the caption's reading**: besides the threshold rule, the *trend reading* of "the chaotic
  properties are strengthened" / "chaos begins to lose": is the mean FLI on the claimed side
  above (claimed state chaotic) or below (regular) the mean on the other side of the value?

Each variant gets the verdict of the one rule (``claims.RULE``, window from the parent's span).
"""
from __future__ import annotations

import numpy as np

from ..products import plots
from ..scan import load_spec, read_dataset, run_scan
from ..scan.spec_toml import derive
from ..system import Status
from ..systems.deformed_schwarzschild import initial_states
from .claims import judge

#: The starting radii of the paper's FLI figures (Zhang, Zhou, Liu & Wu, Universe 7, 488 (2021)).
PAPER_R0 = (10.0, 15.0, 30.0, 50.0, 70.0)
POINTS = {"quick": 11, "full": 21}
CONVERGENCE = ("shipped", "sigma-half", "S6", "alpha-1.5", "tangent", "w-1e7", "rem", "sali")
#: The variants read by another indicator than the FLI.
SECOND_READINGS = ("rem", "sali")
#: The readings the shipped scan keeps along its run (``[convergence]``): w/8, w/4, w/2 and w.
CHECKPOINTS = 3


def _variants(spec) -> list[tuple[str, str, dict]]:
    """(key, label, derive changes) of every variant (module doc); the first is the shipped setting."""
    out = [("shipped", f"as shipped ({spec.scheme}, sigma = {spec.step:g}, w = {spec.until:g})",
            {"convergence": {"checkpoints": CHECKPOINTS}}),  # (the results are the shipped ones, bit for bit)
           ("sigma-half", f"sigma/2 = {spec.step / 2:g}", {"integrator": {"step": spec.step / 2}}),
           ("S6", "S6-KahanLi (6th order)", {"integrator": {"scheme": "S6-KahanLi"}}),
           ("alpha-1.5", "alpha = 3/2, sigma = 0.04, tau = 2e6",
            {"integrator": {"alpha": 1.5, "step": 0.04, "until_tau": spec.until}}),
           ("tangent", "tangent-map FLI", {"indicator": {"method": "tangent"}}),
           ("w-1e7", "w = 1e7 (5x longer)", {"integrator": {"until": 1e7}}),
           ("rem", "REM (reversibility error) at 12", {"indicator": {"method": "rem", "threshold": 12.0}}),
           ("sali", "SALI at 1e-8", {"indicator": {"method": "sali", "threshold": 1e-8}})]
    for r0 in PAPER_R0:
        if r0 != spec.params["r0"]:
            out.append((f"r0-{r0:g}", f"r0 = {r0:g}", {"params": {"r0": r0}}))
    for key, delta in (("E", 5e-4), ("L", 0.1)):
        for sgn in (-1, 1):
            value = round(spec.params[key] + sgn * delta, 10)
            out.append((f"{key}-{value:g}", f"{key} = {value:g}", {"params": {key: value}}))
    return out


def window_values(spec, claim, n: int) -> np.ndarray:
    values = np.asarray(spec.axes[0].values)
    half = 0.10 * float(values.max() - values.min())
    return np.linspace(claim.value - half, claim.value + half, n)


def allowed_everywhere(spec) -> bool:
    """Does every orbit of ``spec`` start on H = -1/2 (``system.initial_states``: status OK)?"""
    params, r0, pr0, _, _ = spec.orbit_table()
    _, status = initial_states(params, r0, pr0=pr0)
    return bool(np.all(status == Status.OK))


def _side_figures(claim, ds) -> dict:
    values = np.asarray(ds.axes[0]["values"])
    sign = 1.0 if claim.side == "above" else -1.0
    read, fli = ds.reading(), ds.scores()[0]  # (the map's score: the FLI itself, REM; -log10 SALI)
    out = {}
    for name, mask in (("claimed", sign * (values - claim.value) > 0), ("other", sign * (values - claim.value) < 0)):
        cls = mask & np.isin(read, ("chaotic", "regular"))
        fin = mask & np.isfinite(fli)
        out[name] = {"points": int(mask.sum()), "chaotic": int(np.sum(mask & (read == "chaotic"))),
                     "classified": int(cls.sum()), "mean_fli": float(np.mean(fli[fin])) if fin.any() else float("nan")}
    higher = out["claimed"]["mean_fli"] > out["other"]["mean_fli"]
    out["trend_reading"] = "holds" if higher == (claim.state == "chaotic") else "fails"
    return out


def _unsettled(evidence: dict) -> dict:
    """{"unsettled": ...} of a judged scan that keeps readings at checkpoints; {} otherwise."""
    return {"unsettled": evidence["unsettled"]} if "unsettled" in evidence else {}


def investigate_claim(path, claim, preset: str, out_dir, *, threads=None, show_progress=True, log=None) -> dict:
    """Scan the window of ``claim`` (spec file ``path``) once per variant; the evidence row."""
    spec = load_spec(path, preset)
    span = float(np.ptp(spec.axes[0].values))
    window = window_values(spec, claim, POINTS.get(preset, POINTS["quick"]))
    rows, datasets = [], {}
    for key, label, changes in _variants(spec):
        kept = "-checkpoints" if "convergence" in changes else ""  # (a journal of its own: an older one has none)
        trial = derive(spec, f"{spec.name}-why-{key}{kept}", f"{spec.name}, claim window, {label}",
                       axes=[(spec.axes[0].name, tuple(float(v) for v in window))], **changes)
        if not allowed_everywhere(trial):
            rows.append({"variant": key, "label": label, "skipped": "a start is not allowed in the window"})
            continue
        outcome = run_scan(trial, out_dir, resume=True, threads=threads, show_progress=show_progress, log=log)
        if outcome.interrupted:
            raise KeyboardInterrupt
        ds = read_dataset(outcome.mcap, tolerate_truncation=False)
        datasets[key] = ds
        verdict = judge(claim, ds, span=span)
        rows.append({"variant": key, "label": label, "verdict": verdict["verdict"], "found": verdict["found"],
                     **_side_figures(claim, ds), **_unsettled(verdict["evidence"])})
    base, half = datasets["shipped"], datasets.get("sigma-half")
    disagree = ((base.fli >= base.threshold) != (half.fli >= half.threshold)) if half is not None else None
    again = judge(claim, base, span=span, borderline=disagree)
    return {"figure": claim.figure, "text": claim.text, "axis": claim.axis, "paper_value": claim.value,
            "window": [float(window[0]), float(window[-1])], "variants": rows,
            "sigma_borderline": [float(v) for v in window[disagree]] if disagree is not None else [],
            "verdict_with_sigma_borderline": again["verdict"], "summary": summary(rows), "_datasets": datasets}


def summary(rows: list[dict]) -> str:
    """One sentence from the variants: is the reading converged, and does a nearby parameter reproduce?"""
    ran = [r for r in rows if "verdict" in r]
    conv = [r for r in ran if r["variant"] in CONVERGENCE]
    near = [r for r in ran if r["variant"] not in CONVERGENCE]
    conv_ok = [r["label"] for r in conv if r["verdict"] == "reproduced"]
    near_ok = [r["label"] for r in near if r["verdict"] == "reproduced"]
    trend = [r for r in conv if r["trend_reading"] == "holds"]
    parts = [f"the claim reproduces under {len(conv_ok)} of {len(conv)} numerical settings"
             + (f" ({', '.join(conv_ok)})" if conv_ok else " (the failure is not a numerical artefact)"),
             f"under {len(near_ok)} of {len(near)} nearby parameter sets" + (f" ({', '.join(near_ok)})" if near_ok else ""),
             f"and the trend reading holds under {len(trend)} of {len(conv)} numerical settings"]
    return "; ".join(parts) + "."


def investigation_figure(row: dict):
    """FLI across the window for the numerical variants, threshold dashed, claimed value marked."""
    plt = plots._pyplot()
    fig, ax = plt.subplots(figsize=(6.4, 4.2), constrained_layout=True)
    for key, ds in row["_datasets"].items():
        if key not in CONVERGENCE or key in SECOND_READINGS:  # (the FLI's; REM and SALI have scales of their own)
            continue
        x = np.asarray(ds.axes[0]["values"])
        style = "-o" if key == "shipped" else "--."
        ax.plot(x, ds.fli, style, ms=3, lw=0.9 if key != "shipped" else 1.6, label=key)
    ax.axhline(6.0, ls="--", color="k", lw=0.8, label="threshold 6")
    ax.axvline(row["paper_value"], color="tab:green", lw=1.5, label=f"paper: {row['paper_value']:g}")
    ax.set_xlabel(plots.axis_label(ds, row["axis"]))
    ax.set_yscale("symlog", linthresh=10.0)  # linear around the threshold, logarithmic for long chaotic runs
    ax.set_ylabel("FLI (linear below 10, logarithmic above)")
    ax.set_title(f"Fig. {row['figure']}: the claim's window under the numerical variants", fontsize=9)
    ax.legend(fontsize="x-small", ncol=2)
    return fig
