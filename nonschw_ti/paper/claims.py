"""The paper's claims, confronted one by one with the scans that the shipped specs make.

Each 1-D FLI spec carries its caption's claim (``[[claims]]``: axis, value, side, state). The
verdict follows one rule, written once here (``RULE``) and in docs/reproduction.md:

- the **window** is the claimed value +- 10 % of the scanned span;
- a transition **supports** the claim when, moving from the value into the claimed side, the
  reading changes into the claimed state (side "above": up the axis into the state; side
  "below": down the axis into it), and its bracket's midpoint lies in the window;
- the claim is **reproduced** when a supporting transition exists and at least 2/3 of the
  classified points on the claimed side inside the window (at least two) are in the claimed
  state. Otherwise it is **not reproduced**.

Readings are the robust ones (``indicators.reading``): a point whose instantaneous FLI and sup-FLI
fall on opposite sides of the threshold is *borderline* and counts for neither state.
"""
from __future__ import annotations

import pathlib

import numpy as np

from ..indicators import transitions
from ..products import plots
from ..scan import Dataset, load_spec, read_dataset, run_scan, shipped_specs_dir

RULE = ("reproduced when a transition into the claimed state (moving from the claimed value into the claimed side) "
        "has its bracket's midpoint within +-10 % of the scanned span of the value, and at least 2/3 of the "
        "classified (non-borderline) points on the claimed side inside that window (at least two) are in the "
        "claimed state; otherwise not reproduced")
WINDOW = 0.10


def judge(claim, ds: Dataset, *, span: float | None = None, borderline=None) -> dict:
    """The verdict on one claim from a stored 1-D FLI scan (module doc), with its evidence.

    ``span``: the scanned span the window is a share of (default: this scan's; a scan of the
    window alone passes its parent's). ``borderline``: extra points to read as borderline (e.g.
    where sigma and sigma/2 disagree), a boolean mask. A refined scan is judged on its computed
    points (its filled points repeat their neighbours' orbits)."""
    axis = ds.axes[0]
    values = np.asarray(axis["values"], dtype=np.float64)
    keep = getattr(ds, "own_points", np.ones(values.size, dtype=bool))  # (stand-ins: every point their own)
    span = float(values.max() - values.min()) if span is None else float(span)
    values = values[keep]
    half = WINDOW * span * (1.0 + 1e-9)  # (a grid point exactly at the window's edge is inside)
    sign = 1.0 if claim.side == "above" else -1.0
    other = "regular" if claim.state == "chaotic" else "chaotic"
    read = ds.reading()[keep]
    score, threshold = ds.scores() if hasattr(ds, "scores") else (ds.fli, ds.threshold)  # (the map's own reading)
    fli = score[keep]
    if borderline is not None:
        read = np.where(np.asarray(borderline, bool)[keep] & (read != "n/a"), "borderline", read)
        fli = np.where(read == "borderline", np.nan, fli)  # (left out of the neighbours, as reading() does)
    found = transitions(axis["name"], list(values), fli, ds.status[keep], threshold, ds.sup_fli[keep])
    near = [t for t in found if abs(0.5 * (t["between"][0] + t["between"][1]) - claim.value) <= half]
    supporting = [t for t in near if t["to"] == (claim.state if sign > 0 else other)]
    side = (sign * (values - claim.value) > 0) & (sign * (values - claim.value) <= half)
    classified = side & np.isin(read, ("chaotic", "regular"))
    n_state = int(np.sum(classified & (read == claim.state)))
    share = n_state / max(1, int(classified.sum()))
    ok = bool(supporting) and int(classified.sum()) >= 2 and share >= 2.0 / 3.0
    unsettled = {}
    if getattr(ds, "readings", None) is not None:  # [convergence]: the points of the window still changing class
        changed = ds.unsettled()[keep]
        window = np.abs(values - claim.value) <= half
        unsettled = {"unsettled": {"in_window": int(np.sum(window & changed)), "window_points": int(window.sum()),
                                   "claimed_side": int(np.sum(side & changed)), "map": ds.unsettled_fraction()}}
    return {
        "figure": claim.figure, "text": claim.text, "axis": claim.axis, "paper_value": claim.value,
        "side": claim.side, "to": claim.state, "found": [v for t in near for v in t["between"]],
        "verdict": "reproduced" if ok else "not reproduced",
        "evidence": {"window": [claim.value - half, claim.value + half],
                     "supporting": [t["between"] for t in supporting],
                     "all_transitions": [{"between": t["between"], "to": t["to"]} for t in found],
                     "claimed_side": {"points": int(side.sum()), "classified": int(classified.sum()),
                                      claim.state: n_state, "borderline": int(np.sum(side & (read == "borderline")))},
                     "spec": ds.name, "preset": ds.meta["preset"] or None, "n_points": int(values.size),
                     **unsettled},
    }


def claim_specs() -> list[pathlib.Path]:
    """The shipped specs that carry claims."""
    return [p for p in sorted(shipped_specs_dir().glob("fig*.toml")) if load_spec(p).claims]


def run_claims(preset: str = "quick", out_dir="runs", *, threads=None, show_progress=True, log=None,
               figures=None) -> tuple:
    """Run (or reuse the journals of) every spec with claims (or those of ``figures``, e.g.
    {"6a", "8b"}); returns (verdict rows, datasets)."""
    rows, datasets = [], {}
    for path in claim_specs():
        spec = load_spec(path, preset)
        if figures is not None and not {c.figure for c in spec.claims} & set(figures):
            continue
        outcome = run_scan(spec, out_dir, resume=True, threads=threads, show_progress=show_progress, log=log)
        if outcome.interrupted:
            raise KeyboardInterrupt
        ds = read_dataset(outcome.mcap, tolerate_truncation=False)
        datasets[spec.name] = ds
        rows += [judge(c, ds) for c in spec.claims]
    return rows, datasets


def claim_figure(ds: Dataset, row: dict):
    """The threshold plot of the claim's scan with the claimed value and its window marked."""
    fig = plots.threshold_plot(ds)
    ax = fig.axes[0]
    lo, hi = row["evidence"]["window"]
    ax.axvspan(lo, hi, color="0.85", zorder=0, label="window +-10 %")
    ax.axvline(row["paper_value"], color="tab:green", lw=1.5, label=f"paper: {row['axis']} {row['side']} "
               f"{row['paper_value']:g} -> {row['to']}")
    ax.set_title(f"Fig. {row['figure']}: {row['verdict']}")
    ax.legend(fontsize="small", loc="best")
    return fig
