"""The qualitative statements judged on the whole section: the chaotic fraction of each panel's
phase space.

A statement of the paper ("chaos is strengthened as Q grows") is about the whole phase space
of its panels, not about the seven orbits drawn. So each panel gets a map of initial conditions
over the allowed region of its section (``allowed_box``): a grid of (r0, p_r0) on theta = pi/2,
p_theta > 0 from the constraint H = -1/2, at the panel's parameters (E, L, Q, k0..k3), with the
paper's FLI reading (two-particle FLI at w = 2e6, S4, sigma = 4, d0 = 1e-8, threshold 6). Cells
outside the allowed region start nowhere (status ``forbidden``) and are not counted. The map keeps
its sigma / 2 twin (``[convergence] half_step``, the scans' own implementation: each twin cell's
orbit run again at sigma / 2 in the same tile), to see how much the reading owes to the step: on
every cell of a dense map, and on the start grid's cells (``REFINE_FROM`` a side, the points that
level 0 of the refined map computes) for a refined one, where the fraction at sigma on those
cells is compared with it.

Per panel (``panel_fraction``): the **chaotic fraction** of the classified cells (the robust
reading: a borderline cell, its FLI and sup-FLI on opposite sides of the threshold, counts for
neither state; an orbit that ended, captured or escaped, neither), with a 95 % interval: the Wilson
score interval of a binomial proportion over the cells, widened on both sides by the difference
between the fractions at sigma and sigma / 2 on the twin's cells (the numerical uncertainty); and
the mean Lyapunov exponent of the chaotic cells.

The verdict (``RULE``, ``verdict``) compares consecutive panels in the order listed.
"""
from __future__ import annotations

import math

import numpy as np

from ..errors import NonschwError
from ..scan.spec import ScanSpec
from ..scan.spec_toml import derive
from ..systems.deformed_schwarzschild import Params, p_theta_squared
from ..system import Status

#: Cells per axis of a panel's map, by the claims' preset.
GRID = {"quick": 32, "full": 128}
#: Maps of more cells a side than this are refined from a start grid of this many
#: (``scan.refine``: computed only where order meets chaos; every cell it computes is the dense
#: map's, the others take a coarser cell's class), where their size is REFINE_FROM times a power of 2.
REFINE_FROM = 32
#: The two-sided 95 % quantile of the normal distribution.
Z95 = 1.959963984540054
RULE = ("per panel, the chaotic fraction of the allowed cells of its section's phase-space map (robust reading; "
        "two-particle FLI at w = 2e6, S4, sigma = 4) with a 95 % interval (Wilson, over the cells, widened by the "
        "difference between the fractions at sigma and sigma/2 on the same cells: all of them for a dense map, the "
        f"{REFINE_FROM} x {REFINE_FROM} start grid of a refined one); along the panels in the order listed, a step is resolved when the "
        "intervals of the two panels do not overlap. Not consistent when a resolved step goes against the stated "
        "trend; otherwise not resolved when some step is not resolved; otherwise consistent")


def allowed_box(params: Params, r_hint: float, *, r_far: float | None = None) -> tuple[float, float, float]:
    """(r_lo, r_hi, p_max): the box around the allowed region of the section theta = pi/2 that
    holds ``r_hint``: the r interval where p_theta^2(r, pi/2, p_r = 0) >= 0, and the largest |p_r|
    allowed in it (p_theta^2 = C(r) - r^2 f p_r^2 / (1 + h), so p_r^2 <= C (1 + h) / (r^2 f))."""
    p = np.array([params.E, params.L, params.Q, params.k0, params.k1, params.k2, params.k3])
    far = max(1000.0, 20.0 * r_hint) if r_far is None else r_far
    r = np.linspace(2.0 + 1e-6, far, 200_001)
    c = p_theta_squared(r, math.pi / 2, 0.0, p)
    i = int(np.searchsorted(r, r_hint))
    if not (0 < i < r.size and c[i] > 0.0):
        raise NonschwError(f"r0 = {r_hint:g} is not in the allowed region of the section at {params}")
    lo = i
    while lo > 0 and c[lo - 1] > 0.0:
        lo -= 1
    hi = i
    while hi < r.size - 1 and c[hi + 1] > 0.0:
        hi += 1
    ri = r[lo:hi + 1]
    one_plus_h = 1.0 + p[3] + p[4] / ri + p[5] / ri ** 2 + p[6] / ri ** 3
    p_max = float(np.sqrt(np.max(c[lo:hi + 1] * one_plus_h / (ri * ri * (1.0 - 2.0 / ri)))))
    return float(r[max(lo - 1, 0)]), float(r[min(hi + 1, r.size - 1)]), p_max


def cell_centres(lo: float, hi: float, n: int) -> tuple[float, ...]:
    """``n`` cell centres spanning [lo, hi]."""
    return tuple(float(v) for v in lo + (np.arange(n) + 0.5) * (hi - lo) / n)


def refine_table(n: int) -> dict | None:
    """The [refine] table of an n x n map (None: dense)."""
    ratio = n // REFINE_FROM
    if n > REFINE_FROM and n % REFINE_FROM == 0 and ratio & (ratio - 1) == 0:
        return {"start": [REFINE_FROM, REFINE_FROM]}
    return None


def panel_maps(spec: ScanSpec, n: int, reading: dict) -> list[ScanSpec]:
    """Per panel of ``spec``: its phase-space map, an n x n FLI scan over (r0, pr0) with the
    ``reading`` tables (``derive``'s integrator and indicator changes: the paper's,
    ``statements.reading_changes()``), refined where ``refine_table`` says so, with its sigma / 2
    twin (``[convergence] half_step``): every cell of a dense map, the start grid of a refined one."""
    axis = spec.axes[0]
    out = []
    for p, value in enumerate(axis.values):
        params = {**spec.params, axis.name: value}
        base = Params(**{k: params[k] for k in ("E", "L", "Q", "k0", "k1", "k2", "k3")})
        hints = spec.section_r0[p] if spec.kind == "section" else (params["r0"],)
        r_lo, r_hi, p_max = allowed_box(base, float(np.median(hints)))
        axes = [("r0", cell_centres(r_lo, r_hi, n)), ("pr0", cell_centres(-p_max, p_max, n))]
        refine = refine_table(n)
        what = (f"{spec.name} panel {p} ({axis.name} = {value:g}): FLI over the allowed (r0, p_r0) of its section, "
                f"with its sigma/2 twin" + (f" on its {REFINE_FROM} x {REFINE_FROM} start grid" if refine else ""))
        out.append(derive(spec, f"{spec.name}-panel{p}-map{n}-twin", what,
                          params={axis.name: value, "r0": None, "pr0": None}, axes=axes,
                          integrator=reading["integrator"], indicator=reading["indicator"], refine=refine,
                          convergence={"half_step": True if refine else 1}))
    return out


def wilson(k: int, n: int, z: float = Z95) -> tuple[float, float]:
    """The Wilson score interval of k successes in n trials ((0, 1) for n = 0)."""
    if n == 0:
        return 0.0, 1.0
    p = k / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    # (at k = 0 or k = n the bound is 0 or 1 exactly, which rounding can miss by an ulp)
    return (0.0 if k == 0 else max(0.0, centre - half)), (1.0 if k == n else min(1.0, centre + half))


def allowed_cells(ds) -> np.ndarray:
    """Which cells of a phase-space map start on the constraint (p_theta^2 > 0), from their
    coordinates: a refined map's filled cells too, whatever the coarser cell they show."""
    row = np.stack([ds.arrays[k] for k in ("E", "L", "Q", "k0", "k1", "k2", "k3")], axis=-1)
    return p_theta_squared(ds.arrays["r0"], math.pi / 2, ds.arrays["pr0"], row) > 0.0


def _counts(ds, cells=None, read=None) -> dict:
    """The panel's cell counts (of ``cells`` only, a mask, where given), by the robust reading
    ``read`` (default: the map's, ``Dataset.reading``)."""
    status = ds.status
    read = ds.reading() if read is None else read
    allowed = allowed_cells(ds) & (True if cells is None else cells)
    chaotic, regular = allowed & (read == "chaotic"), allowed & (read == "regular")
    return {"allowed": int(allowed.sum()), "forbidden": int((~allowed).sum()),
            "ended": int((allowed & (status != int(Status.OK))).sum()),
            "borderline": int((allowed & (read == "borderline")).sum()),
            "chaotic": int(chaotic.sum()), "cells": int((chaotic | regular).sum()),
            "mean_lyapunov_chaotic": float(np.mean(ds.lyapunov[chaotic])) if chaotic.any() else float("nan")}


def twin_cells(ds) -> np.ndarray:
    """The cells of the map ``ds`` that have a sigma / 2 twin (``[convergence] half_step``)."""
    if ds.twin_cells is None:
        raise NonschwError(f"{ds.name}: has no sigma/2 twin (a phase-space map keeps one: [convergence] half_step)")
    return ds.twin_cells


def _fraction(c: dict) -> float:
    return c["chaotic"] / c["cells"] if c["cells"] else float("nan")


def panel_fraction(value: float, ds) -> dict:
    """A panel's measured figure (module doc) from its map at sigma and the map's twin at sigma / 2."""
    cells = twin_cells(ds)
    c, h, same = _counts(ds), _counts(ds, cells, ds.twin_reading()), _counts(ds, cells)
    fraction, half, at_sigma = _fraction(c), _fraction(h), _fraction(same)
    numerical = abs(at_sigma - half) if same["cells"] and h["cells"] else 1.0
    lo, hi = wilson(c["chaotic"], c["cells"])
    return {"value": float(value), **c, "fraction": fraction, "low": max(0.0, lo - numerical),
            "high": min(1.0, hi + numerical), "fraction_half_step": half, "fraction_twin_cells": at_sigma,
            "twin_cells": h["cells"], "numerical": numerical}


def verdict(trend: str, panels: list[dict]) -> str:
    """``RULE`` on the panels' intervals, in the order listed."""
    sign = 1 if trend == "stronger" else -1
    unresolved = False
    for a, b in zip(panels, panels[1:]):
        up, down = b["low"] > a["high"], b["high"] < a["low"]
        if (up and sign < 0) or (down and sign > 0):
            return "not consistent"
        unresolved |= not (up or down)
    return "not resolved" if unresolved else "consistent"


def maps_figure(row: dict, maps: list, sections=None):
    """The panels' phase-space maps side by side on one colour scale (``colors.fli_scale``),
    forbidden cells blank, ended orbits grey, the drawn orbits' section points on top (black),
    each panel titled with its chaotic fraction and interval."""
    from ..products import plots
    from ..products.colors import fli_scale

    plt = plots._pyplot()
    n = len(maps)
    fig, axs = plt.subplots(1, n, figsize=plots._size(3.6 * n, 3.4), constrained_layout=True, squeeze=False,
                            sharey=False)
    scale = fli_scale(maps[0].threshold)
    mesh = None
    for p, (ax, ds, frac) in enumerate(zip(axs[0], maps, row["fractions"])):
        (a0, a1) = ds.axes
        x, y = np.asarray(a0["values"]), np.asarray(a1["values"])
        grid = ds.grid("fli").T
        status = ds.grid("status").T
        ended = np.where((status != int(Status.OK)) & (status != int(Status.FORBIDDEN)), 1.0, np.nan)
        mesh = ax.pcolormesh(x, y, np.ma.masked_invalid(grid), shading="nearest",
                             cmap=scale.colormap().with_extremes(bad=(1.0, 1.0, 1.0, 0.0)),
                             norm=scale.norm(), rasterized=grid.size > plots.RASTER_CELLS)
        ax.pcolormesh(x, y, np.ma.masked_invalid(ended), shading="nearest", cmap="Greys", vmin=0, vmax=2)
        if sections is not None:
            for pts in sections.sections.values():
                if int(pts["panel"]) == p:
                    ax.plot(pts["r"], pts["p_r"], ".", ms=0.8, color="k", alpha=0.6)
        ax.set_xlim(x[0], x[-1])
        ax.set_ylim(y[0], y[-1])
        ax.set_xlabel(plots.axis_label(ds, a0["name"]))
        if p == 0:
            ax.set_ylabel("p_r")
        ax.set_title(f"{row['axis']} = {frac['value']:g}: {frac['fraction']:.2f} [{frac['low']:.2f}, {frac['high']:.2f}]"
                     f"\n({frac['chaotic']}/{frac['cells']} cells)", fontsize="small")
    cbar = fig.colorbar(mesh, ax=axs[0].tolist(), extend="both")
    cbar.set_label(f"FLI at w = 2e6 ({scale.label})", fontsize="x-small")
    fig.suptitle(f"Fig. {row['figure']}: chaos {row['trend']} along {row['axis']}: {row['verdict']}\n"
                 "(blank: outside the allowed region; grey: the orbit ended; black: the drawn orbits' sections)",
                 fontsize="medium")
    return fig
