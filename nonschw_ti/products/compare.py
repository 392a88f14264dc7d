"""Comparing two stored scans: per-quantity differences and changed classifications.

The quantities are compared on the cells whose orbit both journals computed. A refined map's
filled cells (``scan.refine``) are reported apart: how many there are and where their class
differs from the other journal's own orbit there. Two FLI scans that read the FLI differently
(final value vs first passage of the threshold) are refused unless the caller allows it."""
from __future__ import annotations

import dataclasses

import numpy as np

from ..errors import NonschwError
from ..indicators import declared_outputs
from ..scan.dataset import Dataset, read_dataset

#: The per-orbit quantities compared besides the indicator outputs (``quantities``).
RUN_QUANTITIES = ("w", "tau", "max_dj", "final_dj", "steps", "crossings")


def quantities() -> tuple[str, ...]:
    """What is compared per orbit: every declared indicator output, then RUN_QUANTITIES."""
    return tuple(declared_outputs()) + RUN_QUANTITIES


@dataclasses.dataclass
class Comparison:
    rows: list          # [{"quantity", "max_abs", "max_rel", "n_differ"}]
    status_changed: list  # [orbit]
    class_changed: list   # [{"orbit", "values", "a", "b", "fli_a", "fli_b"}] (FLI maps; others: "<output>_a", ...)
    points_differ: list   # [orbit] sections / samples that differ beyond tolerance
    identical: bool
    within_tolerance: bool
    filled: dict = dataclasses.field(default_factory=dict)  # {"a", "b": filled cells, "class_changed": [rows]}
    readings: tuple = ()  # (A's, B's) FLI reading, "final" or "first passage"
    same_bits: bool = False  # every compared value equal bit for bit (identical: the whole data too)
    # with [convergence] in either: {"a", "b": Dataset.unsettled_fraction or None, "class_changed_unsettled":
    # how many of the orbits whose class differs changed class in the last doubling of A or B}
    unsettled: dict = dataclasses.field(default_factory=dict)


def _rel(a, b):
    scale = np.maximum(np.abs(a), np.abs(b))
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(scale > 0, np.abs(a - b) / scale, 0.0)


def _arrays_differ(a: np.ndarray, b: np.ndarray, rtol: float) -> bool:
    if a.shape != b.shape:
        return True
    nan_a, nan_b = np.isnan(a), np.isnan(b)
    if np.any(nan_a != nan_b):
        return True
    return bool(np.any(_rel(a[~nan_a], b[~nan_b]) > rtol))


def _class_rows(a: Dataset, b: Dataset, where: np.ndarray) -> list:
    ca, cb = a.classification(), b.classification()
    rows = []
    for o in np.flatnonzero(where & (ca != cb)):
        values = [a.arrays[ax["name"] if ax["name"] in a.arrays else a.system.start_names[0]][o] for ax in a.axes]
        rows.append({"orbit": int(o), "values": [float(v) for v in values], "a": str(ca[o]),
                     "b": str(cb[o]), f"{a.shows.name}_a": float(a.values[o]),
                     f"{b.shows.name}_b": float(b.values[o])})
    return rows


def check_same_grid(a: Dataset, b: Dataset) -> None:
    """Refuse (``NonschwError``, one line) two datasets that do not cover the same grid: kind, shape,
    orbits, system and axis values."""
    if a.n_orbits != b.n_orbits or a.kind != b.kind or a.grid_shape != b.grid_shape:
        raise NonschwError(f"{a.path} and {b.path} cover different grids ({a.kind} {a.grid_shape} x "
                           f"{a.n_orbits} orbits vs {b.kind} {b.grid_shape} x {b.n_orbits})")
    if a.system.name != b.system.name:
        raise NonschwError(f"{a.path} holds orbits of {a.system.name}, {b.path} of {b.system.name}")
    for ax_a, ax_b in zip(a.axes, b.axes):
        if ax_a["name"] != ax_b["name"] or not np.allclose(ax_a["values"], ax_b["values"], rtol=1e-12, atol=0):
            raise NonschwError(f"{a.path} and {b.path} scan different axis values ({ax_a['name']} vs {ax_b['name']})")


def compare_datasets(a: Dataset, b: Dataset, rtol: float = 0.0, *, readings_differ: bool = False) -> Comparison:
    """Differences between two datasets over the same grid (raises ``NonschwError`` otherwise),
    on the cells both computed; FLI scans with different readings need ``readings_differ``."""
    check_same_grid(a, b)
    readings = (a.reading_name, b.reading_name) if a.kind == "fli" else ()
    if readings and readings[0] != readings[1] and not readings_differ:
        raise NonschwError(f"{a.path} reads the {readings[0]} FLI, {b.path} the {readings[1]} FLI "
                           f"(indicator.stop_at_threshold); their classes differ by definition at borderline "
                           f"orbits: add --readings-differ to compare them anyway")
    both = a.computed & b.computed
    rows = []
    exact = True
    missing_q = np.full(a.n_orbits, np.nan)  # (an output one journal lacks reads as NaN there)
    for q in (q for q in quantities() if q in a.arrays or q in b.arrays):
        x = a.arrays.get(q, missing_q)[both].astype(np.float64)
        y = b.arrays.get(q, missing_q)[both].astype(np.float64)
        nan_mismatch = np.isnan(x) != np.isnan(y)
        fin = ~np.isnan(x) & ~np.isnan(y)
        rel = _rel(x[fin], y[fin])
        absd = np.abs(x[fin] - y[fin])
        n_differ = int(np.count_nonzero(rel > rtol) + np.count_nonzero(nan_mismatch))
        exact &= bool(np.array_equal(x[fin], y[fin]) and not nan_mismatch.any())
        rows.append({"quantity": q, "max_abs": float(absd.max()) if absd.size else 0.0,
                     "max_rel": float(rel.max()) if rel.size else 0.0, "n_differ": n_differ})
    status_changed = [int(o) for o in np.flatnonzero(both & (a.status != b.status))]
    class_changed = _class_rows(a, b, both) if a.kind == "fli" else []
    filled = {}
    if a.filled.any() or b.filled.any():
        filled = {"a": int(a.filled.sum()), "b": int(b.filled.sum()),
                  "class_changed": _class_rows(a, b, (a.filled & b.computed) | (b.filled & a.computed))}
    points_differ = []
    sec, state = a.system.section_names, a.system.state_names
    for store_a, store_b, cols in ((a.sections, b.sections, (sec[0], sec[1], "w")),
                                   (a.samples, b.samples, ("w", a.clock, "dJ", state[0], "fli"))):
        for o in sorted(set(store_a) | set(store_b)):
            pa, pb = store_a.get(o), store_b.get(o)
            if pa is None or pb is None or any(_arrays_differ(pa[c], pb[c], rtol) for c in cols):
                points_differ.append(int(o))
            elif any(not np.array_equal(pa[c], pb[c], equal_nan=True) for c in cols):
                exact = False
    missing = bool(np.any(a.present != b.present))
    within = (not missing and all(r["n_differ"] == 0 for r in rows) and not status_changed
              and not class_changed and not points_differ)
    return Comparison(rows=rows, status_changed=status_changed, class_changed=class_changed,
                      points_differ=points_differ, identical=within and exact and a.digest == b.digest,
                      within_tolerance=within, filled=filled, readings=readings,
                      same_bits=within and exact, unsettled=_unsettled(a, b, class_changed))


def _unsettled(a: Dataset, b: Dataset, class_changed: list) -> dict:
    """Each map's unsettled fraction ([convergence]) and how many of the orbits whose class differs
    between A and B changed class in the last doubling of either; {} when neither keeps readings."""
    if a.readings is None and b.readings is None:
        return {}
    changed = np.zeros(a.n_orbits, dtype=bool)
    for d in (a, b):
        if d.readings is not None:
            changed |= d.unsettled()
    return {"a": None if a.readings is None else a.unsettled_fraction(),
            "b": None if b.readings is None else b.unsettled_fraction(),
            "class_changed_unsettled": int(sum(changed[r["orbit"]] for r in class_changed))}


def _unsettled_words(u: dict | None) -> str:
    if u is None:
        return "no readings at checkpoints"
    if not u["of"]:
        return "no orbit read at the last two checkpoints"
    return (f"{u['changed']} of {u['of']} orbits changed class from {u['between'][0]:g} to {u['between'][1]:g} "
            f"({100 * u['fraction']:.1f} %, 95 % interval {100 * u['low']:.1f}-{100 * u['high']:.1f} %)")


def format_comparison(a: Dataset, b: Dataset, c: Comparison, rtol: float) -> str:
    lines = [f"A: {a.path}  ({a.name}, {int(a.computed.sum())}/{a.n_orbits} orbits computed)",
             f"B: {b.path}  ({b.name}, {int(b.computed.sum())}/{b.n_orbits} orbits computed)",
             f"tolerance: rtol = {rtol:g}; compared on the {int((a.computed & b.computed).sum())} cells both computed"]
    if c.readings and c.readings[0] != c.readings[1]:
        lines.append(f"READINGS DIFFER: A reads the {c.readings[0]} FLI, B the {c.readings[1]} FLI")
    lines += ["",
             f"{'quantity':10} {'max |A-B|':>12} {'max rel':>12} {'# beyond':>9}"]
    for r in c.rows:
        lines.append(f"{r['quantity']:10} {r['max_abs']:12.4e} {r['max_rel']:12.4e} {r['n_differ']:9d}")
    lines.append("")
    if c.status_changed:
        lines.append(f"status changed for {len(c.status_changed)} orbits: {c.status_changed[:20]}")
    if c.class_changed:
        lines.append(f"classification changed for {len(c.class_changed)} orbits:")
        value_a, value_b = (k for k in c.class_changed[0] if k.endswith(("_a", "_b")))
        width = 9 if (value_a, value_b) == ("fli_a", "fli_b") else 11
        lines.append(f"  {'orbit':>6} {'at':>24} {'A':>8} {'B':>8} {value_a[:-2].upper() + ' A':>{width}} "
                     f"{value_b[:-2].upper() + ' B':>{width}}")
        for row in c.class_changed[:50]:
            at = ", ".join(f"{v:.6g}" for v in row["values"])
            lines.append(_class_line(row, at))
    if c.points_differ:
        lines.append(f"section points / samples differ for orbits {c.points_differ[:20]}")
    if c.filled:
        changed = c.filled["class_changed"]
        lines.append(f"filled cells (refined maps; not compared above): A {c.filled['a']}, B {c.filled['b']}; "
                     f"class differs from the other's computed orbit at {len(changed)}")
        for row in changed[:50]:
            at = ", ".join(f"{v:.6g}" for v in row["values"])
            lines.append(_class_line(row, at))
    if c.unsettled:
        lines.append(f"unsettled: A {_unsettled_words(c.unsettled['a'])}; B {_unsettled_words(c.unsettled['b'])}")
        if c.class_changed:
            lines.append(f"  of the {len(c.class_changed)} orbits whose class differs, "
                         f"{c.unsettled['class_changed_unsettled']} changed class in the last doubling of A or B")
    verdict = ("identical (bit for bit)" if c.identical
               else "identical (bit for bit) on the cells both computed" if c.same_bits
               else "equal within tolerance" if c.within_tolerance else "DIFFERENT beyond tolerance")
    lines.append(f"verdict: {verdict}")
    return "\n".join(lines)


def _class_line(row: dict, at: str) -> str:
    """One row of the changed classes: orbit, where, A's and B's class and value (the FLI, SALI, ...)."""
    keys = [k for k in row if k.endswith(("_a", "_b"))]
    form = "9.3f" if keys == ["fli_a", "fli_b"] else "11.4g"
    return f"  {row['orbit']:6d} {at:>24} {row['a']:>8} {row['b']:>8} {row[keys[0]]:{form}} {row[keys[1]]:{form}}"


def compare_files(path_a, path_b, rtol: float = 0.0, *, readings_differ: bool = False):
    a, b = read_dataset(path_a, tolerate_truncation=False), read_dataset(path_b, tolerate_truncation=False)
    return a, b, compare_datasets(a, b, rtol, readings_differ=readings_differ)


__all__ = ["Comparison", "check_same_grid", "compare_datasets", "compare_files", "format_comparison"]
