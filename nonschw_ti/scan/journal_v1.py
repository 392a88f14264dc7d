"""The journal layout of versions 0.1 to 0.3 (package ``nonschw_ti.v1``), read and never written.

v1 stored every system's numbers in the paper's slots: seven parameter fields (``E L Q k0 k1 k2
k3``), two start fields (``r0 pr0``), two axis fields (``axis0 axis1``) and five state columns
(``r theta p_r p_theta tau``), a system with other names in the same places (Henon-Heiles' y0
in ``r0``). ``upgrade`` turns each v1 message into the fields of its v2 twin
(``scan.journal``), by this slot table and the system the stored spec names, so that a v1 journal
reads as the v2 journal the same run writes now, value for value (and digest for digest).
"""
from __future__ import annotations

import numpy as np

PACKAGE = "nonschw_ti.v1"
#: The slot table: the paper's metric's names, kept for every system.
PARAM_SLOTS = ("E", "L", "Q", "k0", "k1", "k2", "k3")
START_SLOTS = ("r0", "pr0")
AXIS_SLOTS = ("axis0", "axis1")
STATE_SLOTS = ("r", "theta", "p_r", "p_theta", "tau")
#: A section point's columns (``System.section_names`` of the metric) as SectionPoints fields.
SECTION_FIELDS = {"r": "r", "p_r": "p_r", "w": "w", "tau": "tau", "dJ": "dj", "theta": "theta", "p_theta": "p_theta"}
#: The columns every v1 history has, as OrbitSamples fields (the state's under STATE_SLOTS).
SAMPLE_FIELDS = {"w": "w", "tau": "tau", "dJ": "dj", "r": "r", "theta": "theta", "p_r": "p_r", "p_theta": "p_theta",
                 "fli": "fli", "megno": "megno"}

#: message name -> [(field, type, repeated)], numbered 1, 2, ... in order (ScanTile: ``SCAN_TILE``).
SCHEMAS: dict[str, list[tuple[str, str, bool]]] = {
    "ScanMeta": [
        ("name", "string", False), ("kind", "string", False), ("description", "string", False),
        ("spec_json", "string", False), ("spec_toml", "string", False), ("spec_digest", "string", False),
        ("preset", "string", False), ("axis_names", "string", True), ("grid_shape", "int64", True),
        ("n_orbits", "int64", False), ("tile_size", "int64", False), ("n_tiles", "int64", False),
        ("package_version", "string", False), ("taichi_version", "string", False),
        ("numpy_version", "string", False), ("python_version", "string", False),
        ("platform", "string", False), ("git_commit", "string", False), ("arch", "string", False),
        ("threads", "int64", False), ("started", "string", False), ("finished", "string", False),
        ("complete", "bool", False), ("state", "string", False), ("resumed", "int64", False),
        ("lanes", "int64", False), ("extended_from", "string", False),
    ],
    "SectionPoints": [
        ("tile", "int64", False), ("orbit", "int64", False), ("panel", "int64", False), ("member", "int64", False),
        ("r0", "double", False), ("status", "int32", False), ("crossings", "int64", False),
        ("r", "double", True), ("p_r", "double", True), ("w", "double", True), ("tau", "double", True),
        ("dj", "double", True), ("theta", "double", True), ("p_theta", "double", True),
    ],
    "OrbitSamples": [
        ("tile", "int64", False), ("orbit", "int64", False), ("panel", "int64", False), ("member", "int64", False),
        ("r0", "double", False), ("scheme", "string", False), ("step", "double", False), ("status", "int32", False),
        ("w", "double", True), ("tau", "double", True), ("dj", "double", True), ("r", "double", True),
        ("theta", "double", True), ("p_r", "double", True), ("p_theta", "double", True),
        ("fli", "double", True), ("megno", "double", True),
    ],
}
#: ScanTile's fields besides the indicator outputs, with their numbers.
SCAN_TILE: list[tuple[str, str, bool, int]] = [
    ("tile", "int64", False, 1), ("orbit", "int64", True, 2), ("panel", "int64", True, 3),
    ("member", "int64", True, 4), ("E", "double", True, 5), ("L", "double", True, 6), ("Q", "double", True, 7),
    ("k0", "double", True, 8), ("k1", "double", True, 9), ("k2", "double", True, 10), ("k3", "double", True, 11),
    ("r0", "double", True, 12), ("pr0", "double", True, 13), ("axis0", "double", True, 14),
    ("axis1", "double", True, 15), ("status", "int32", True, 19), ("steps", "int64", True, 20),
    ("w", "double", True, 21), ("tau", "double", True, 22), ("max_dj", "double", True, 23),
    ("final_dj", "double", True, 24), ("crossings", "int64", True, 25), ("level", "int64", False, 27),
]
#: The messages whose layout changed in v2; the others (Readings, HalfStep, EndStates,
#: TileTiming) are the same in both and are taken as they are.
CHANGED = ("ScanMeta", "ScanTile", "SectionPoints", "OrbitSamples")


class LayoutError(ValueError):
    """A v1 message that does not fit its own layout (the text says what)."""


def upgrade(schema: str, d: dict, system, n_axes: int, history_order) -> dict:
    """The fields of the v2 twin of the v1 message ``d`` (``journal.message_arrays``) of ``schema``,
    for orbits of ``system`` in a scan of ``n_axes`` axes. ``history_order(names)`` orders a
    sample's columns as the v2 writer does. Raises ``LayoutError`` for columns of unequal lengths."""
    if schema == "ScanMeta":
        return d
    if schema == "ScanTile":
        n = d["orbit"].size
        out = {k: v for k, v in d.items() if k not in PARAM_SLOTS + START_SLOTS + AXIS_SLOTS}
        out.update(params=_block(d, PARAM_SLOTS[:len(system.param_names)], n), param_width=len(system.param_names),
                   starts=_block(d, START_SLOTS, n), start_width=len(START_SLOTS),
                   axes=_block(d, AXIS_SLOTS[:n_axes], n), axis_width=n_axes)
        return out
    keys = {k: d[k] for k in ("tile", "orbit", "panel", "member", "status")}
    if schema == "SectionPoints":
        names = dict(zip(SECTION_FIELDS, system.section_names))
        columns = [names[c] for c in SECTION_FIELDS]
        return {**keys, "start": d["r0"], "crossings": d["crossings"], "columns": columns,
                "values": _rows(d, list(SECTION_FIELDS.values()))}
    names = dict(zip(STATE_SLOTS, system.state_names))
    fields = {names.get(c, c): f for c, f in SAMPLE_FIELDS.items()}
    fields.update({f: f for f in d if f not in _SAMPLE_OWN and isinstance(d[f], np.ndarray)
                   and d[f].size})  # (the newer outputs' columns, where held)
    columns = history_order(list(fields))
    return {**keys, "start": d["r0"], "scheme": d["scheme"], "step": d["step"], "columns": columns,
            "values": _rows(d, [fields[c] for c in columns])}


_SAMPLE_OWN = {f for f, _, _ in SCHEMAS["OrbitSamples"]}


def _block(d: dict, fields, n: int) -> np.ndarray:
    """The per-orbit fields ``fields`` as one row-major (n x len(fields)) block, flattened."""
    for f in fields:
        if d[f].size != n:
            raise LayoutError(f"tile {d['tile']}: {d[f].size} values of {f} for {n} orbits")
    return np.stack([d[f] for f in fields], axis=1).ravel() if fields else np.zeros(0)


def _rows(d: dict, fields) -> np.ndarray:
    """Columns of equal length as one row-major (points x columns) block, flattened."""
    sizes = {d[f].size for f in fields}
    if len(sizes) > 1:
        raise LayoutError(f"points of orbit {d['orbit']} with columns of different lengths {sorted(sizes)}")
    return np.stack([d[f] for f in fields], axis=1).ravel() if fields else np.zeros(0)
