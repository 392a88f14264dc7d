"""The paper's qualitative statements (Figs. 2-5, 7, 9, 11, 13), each with a measured figure.

A section figure shows a few orbits per panel and says, in words, that chaos gets stronger or
weaker from panel to panel ("chaos is stronger for L = 3.85 than for L = 4"). A section cannot
be judged by a number, so each panel's own orbits (the spec's ``section.r0``, the same starts as
the drawn sections) are integrated again with the paper's FLI reading: two-particle FLI at
w = 2e6, S4, sigma = 4, d0 = 1e-8, threshold 6 (``measuring_specs``: one derived 1-D FLI scan
over r0 per panel; a 1-D FLI figure such as Fig. 4 is re-read at w = 2e6 on its own axis).
Per panel the measured figure is the **fraction of chaotic orbits** (robust reading: borderline
points count for neither state) and their **mean Lyapunov exponent** lambda = ln(10) FLI / w.

The seven-orbit verdict (``STATEMENT_RULE``): a statement is **consistent** when, along the panels
in the order listed, the fraction of chaotic orbits never moves against the stated trend and the
mean FLI of the last panel differs from the first in the stated direction; otherwise **not
consistent**. A verdict that moves with one orbit of seven is not evidence, so the statement's
verdict is that of its panels' phase-space maps (``phase_space``: the chaotic fraction of the
whole allowed section, with its interval); the seven-orbit verdict stays beside it.
"""
from __future__ import annotations

import numpy as np

from ..indicators.reading import FLI_THRESHOLD
from ..products import plots
from ..scan import load_spec, read_dataset, run_scan, shipped_specs_dir
from ..scan.spec import ScanSpec
from ..scan.spec_toml import derive
from . import phase_space

STATEMENT_RULE = ("consistent when, along the panels in the order listed, the fraction of chaotic orbits (robust "
                  "reading, two-particle FLI at w = 2e6, S4, sigma = 4) never moves against the stated trend and the "
                  "mean FLI of the last panel differs from the first in the stated direction; otherwise not consistent")
#: The paper's reading of the FLI (Zhang, Zhou, Liu & Wu, Universe 7, 488 (2021)).
READING = {"until": 2e6, "scheme": "S4", "step": 4.0, "d0": 1e-8, "threshold": FLI_THRESHOLD}


def statement_specs() -> list:
    """The shipped specs that carry qualitative statements."""
    return [p for p in sorted(shipped_specs_dir().glob("fig*.toml")) if load_spec(p).statements]


def reading_changes() -> dict:
    """The paper's FLI reading (``READING``) as the tables ``derive`` changes."""
    return {"integrator": {"scheme": READING["scheme"], "step": READING["step"], "until": READING["until"],
                           "alpha": 0.0, "fused": False},
            "indicator": {"kind": "fli", "method": "two-particle", "d0": READING["d0"],
                          "threshold": READING["threshold"], "samples": None}}


def measuring_specs(spec: ScanSpec) -> list:
    """The FLI scans that measure ``spec``'s panels: one per panel (section figures: its r0 list
    at the panel's parameters), or one over the spec's own axis (1-D FLI figures)."""
    changes = reading_changes()
    axis = spec.axes[0]
    if spec.kind == "fli":
        return [derive(spec, f"{spec.name}-reading", f"{spec.name} re-read at w = 2e6 (the paper's FLI reading)",
                       **changes)]
    out = []
    for p, (value, r0s) in enumerate(zip(axis.values, spec.section_r0)):
        out.append(derive(spec, f"{spec.name}-panel{p}",
                          f"{spec.name} panel {p} ({axis.name} = {value:g}): FLI of its section orbits at w = 2e6",
                          params={axis.name: value, "r0": None}, axes=[("r0", tuple(r0s))], **changes))
    return out


def panel_figures(spec: ScanSpec, datasets: list) -> list[dict]:
    """Per panel: the axis value, orbits, classified, chaotic, borderline, fraction chaotic, mean FLI, mean lambda."""
    axis = spec.axes[0]
    groups = ([(v, datasets[0], np.array([p])) for p, v in enumerate(axis.values)] if spec.kind == "fli"
              else [(v, ds, None) for v, ds in zip(axis.values, datasets)])
    rows = []
    for value, ds, pick in groups:
        read, fli, lam = ds.reading(), ds.fli, ds.lyapunov
        if pick is not None:
            read, fli, lam = read[pick], fli[pick], lam[pick]
        classified = np.isin(read, ("chaotic", "regular"))
        n_chaotic = int(np.sum(read == "chaotic"))
        finite = np.isfinite(fli)
        rows.append({"value": float(value), "orbits": int(read.size), "classified": int(classified.sum()),
                     "chaotic": n_chaotic, "borderline": int(np.sum(read == "borderline")),
                     "fraction_chaotic": n_chaotic / max(1, int(classified.sum())),
                     "mean_fli": float(np.mean(fli[finite])) if finite.any() else float("nan"),
                     "mean_lyapunov": float(np.mean(lam[np.isfinite(lam)])) if np.isfinite(lam).any() else float("nan")})
    return rows


def judge_statement(statement, spec: ScanSpec, panels: list[dict], fractions: list[dict] | None = None) -> dict:
    """The verdict on one statement from its panels' measured figures (module doc): that of the
    phase-space ``fractions`` where they were measured, else the seven-orbit one."""
    sign = 1.0 if statement.trend == "stronger" else -1.0
    frac = np.array([p["fraction_chaotic"] for p in panels])
    steps = sign * np.diff(frac)
    mean_first, mean_last = panels[0]["mean_fli"], panels[-1]["mean_fli"]
    ok = bool(np.all(steps >= 0.0)) and bool(sign * (mean_last - mean_first) > 0.0)
    seven = "consistent" if ok else "not consistent"
    return {"figure": statement.figure, "text": statement.text, "axis": spec.axes[0].name,
            "trend": statement.trend, "verdict": phase_space.verdict(statement.trend, fractions) if fractions else seven,
            "seven_orbit_verdict": seven, "panels": panels, "fractions": fractions or [], "spec": spec.name}


def run_statements(out_dir="runs", *, preset: str = "quick", grid: int | None = None, threads=None,
                   show_progress=True, log=None, figures=None) -> tuple:
    """Run (or reuse) the measuring scans of every statement (or those of ``figures``): the
    panels' orbits, and their phase-space maps at ``grid`` x ``grid`` cells (default by
    ``preset``, ``phase_space.GRID``; 0: none). Returns (rows, {spec name: {"orbits": datasets,
    "maps": [the map, with its sigma/2 twin, per panel], "sections": the section scan or None}})."""
    n = phase_space.GRID[preset] if grid is None else grid
    run = lambda s: _run(s, out_dir, threads=threads, show_progress=show_progress, log=log)
    rows, measured = [], {}
    for path in statement_specs():
        spec = load_spec(path)
        if figures is not None and not {st.figure for st in spec.statements} & set(figures):
            continue
        datasets = [run(m) for m in measuring_specs(spec)]
        maps = [run(m) for m in phase_space.panel_maps(spec, n, reading_changes())] if n else []
        fractions = [phase_space.panel_fraction(v, m) for v, m in zip(spec.axes[0].values, maps)]
        sections = run(load_spec(path, preset)) if maps and spec.kind == "section" else None
        measured[spec.name] = {"orbits": datasets, "maps": maps, "sections": sections}
        panels = panel_figures(spec, datasets)
        rows += [judge_statement(st, spec, panels, fractions) for st in spec.statements]
    return rows, measured


def _run(spec: ScanSpec, out_dir, **kwargs):
    outcome = run_scan(spec, out_dir, resume=True, **kwargs)
    if outcome.interrupted:
        raise KeyboardInterrupt
    return read_dataset(outcome.mcap, tolerate_truncation=False)


def statement_figure(row: dict):
    """Fraction of chaotic orbits per panel (bars) and their mean lambda (line, right axis)."""
    plt = plots._pyplot()
    fig, ax = plt.subplots(figsize=(5.0, 3.4), constrained_layout=True)
    labels = [f"{row['axis']} = {p['value']:g}" for p in row["panels"]]
    x = np.arange(len(labels))
    ax.bar(x, [p["fraction_chaotic"] for p in row["panels"]], color="tab:red", alpha=0.7, label="fraction chaotic")
    for xi, p in zip(x, row["panels"]):
        ax.annotate(f"{p['chaotic']}/{p['classified']}" + (f" (+{p['borderline']} bl)" if p["borderline"] else ""),
                    (xi, p["fraction_chaotic"]), xytext=(0, 3), textcoords="offset points", ha="center", fontsize=7)
    ax.set_xticks(x, labels)
    ax.set_ylim(0, 1.15)
    ax.set_ylabel("fraction of chaotic orbits (FLI >= 6 at w = 2e6)")
    twin = ax.twinx()
    twin.plot(x, [p["mean_lyapunov"] for p in row["panels"]], "o-", color="k", lw=1.0, label="mean lambda")
    twin.set_ylabel("mean lambda = ln10 FLI / w")
    ax.set_title(f"Fig. {row['figure']} ({row['trend']} along the panels): {row['verdict']}", fontsize=9)
    return fig

