"""Refined FLI maps: compute the coarse grid, then only where order meets chaos, level by level.

A spec's ``[refine]`` table (``start = [n1, n2]``) asks for a map whose axes hold
``num = start * 2^K`` points but whose orbits are computed in K + 1 levels. Level l is the
grid of ``start * 2^l`` cells; cell ``c`` of level l covers the ``s^d`` finest grid points
``c*s .. c*s + s - 1`` (``s = 2^(K-l)`` along each of the d axes) and is represented by its
first one, the fine point ``c*s``. So the points of level l are among those of level l + 1
(a cell's first child has its parent's point) and every computed point is a grid point of the
dense map: the same orbit, with the same bits.

- **Level 0**: every cell's point is computed.
- **The picture at level l**: a cell whose point was computed at level <= l shows that
  orbit; any other shows its parent's picture (``Refiner.image``).
- **Which cells are refined** after level l, on its picture (``flags``): a cell whose class
  differs from a face neighbour's (classes: regular, chaotic, or the status that ended the
  orbit, so a captured region's edge is refined too), a cell whose FLI lies within ``near`` of
  the threshold (below it only, when orbits stop at the threshold: a stopped orbit's FLI is the
  threshold by construction), a borderline cell (its sup-FLI and its final FLI on opposite sides),
  with ``unsettled = true`` (and ``[convergence] checkpoints``) a cell whose class changed between the
  last checkpoint and the end (``Dataset.unsettled``: the class has not settled in time), and a
  ring of ``guard`` cells around all of those. The children of a refined cell are computed at
  level l + 1 (those whose point is not yet computed).
- **The final map**: every finest cell shows the orbit that its finest computed ancestor
  point holds (``fill_sources``); it is marked ``computed`` only where it is that orbit.

What it can miss: an island (or a chaotic patch) smaller than a cell of the start grid that
touches no refined cell: no level looks inside a cell whose picture agrees with all its
neighbours and lies far from the threshold.

The selection depends only on the data of the levels before, so a run's levels, tiles and bits
are the same however it was interrupted and resumed.
"""
from __future__ import annotations

import dataclasses

import numpy as np

from ..system import NOT_RUN, Status

#: Class codes of a cell's picture: regular, chaotic, ended (ENDED + status), unknown.
REGULAR, CHAOTIC, ENDED, UNKNOWN = 0, 1, 100, -1


@dataclasses.dataclass(frozen=True)
class Refine:
    """A ``[refine]`` table: the start grid, the number of doublings, the FLI margin around the
    threshold that is refined, the width of the guard ring (in cells of the level), and whether
    cells whose class has not settled (changed since the last checkpoint) are refined too."""

    start: tuple[int, ...]
    levels: int
    near: float = 0.5
    guard: int = 1
    unsettled: bool = False

    def as_dict(self) -> dict:
        out = {"start": list(self.start), "levels": self.levels, "near": self.near, "guard": self.guard}
        if self.unsettled:  # (absent when false: the digests of older refined maps hold)
            out["unsettled"] = True
        return out

    @classmethod
    def from_dict(cls, d: dict) -> "Refine":
        return cls(start=tuple(int(n) for n in d["start"]), levels=int(d["levels"]), near=float(d["near"]),
                   guard=int(d["guard"]), unsettled=bool(d.get("unsettled", False)))

    def shape(self, level: int) -> tuple[int, ...]:
        """The cells of ``level`` along each axis (start * 2^level)."""
        return tuple(n << level for n in self.start)

    @property
    def fine_shape(self) -> tuple[int, ...]:
        return self.shape(self.levels)

    def stride(self, level: int) -> int:
        """Finest grid points per cell of ``level`` along each axis."""
        return 1 << (self.levels - level)

    def points(self, level: int) -> np.ndarray:
        """The flat (C order) fine-grid index of every cell's point at ``level``, shaped as the level."""
        s = self.stride(level)
        idx = np.ix_(*[np.arange(n) * s for n in self.shape(level)])
        return np.ravel_multi_index(idx, self.fine_shape)


def _upsample(a: np.ndarray) -> np.ndarray:
    """Each cell of ``a`` as its 2^d children (the next level's shape)."""
    for axis in range(a.ndim):
        a = np.repeat(a, 2, axis=axis)
    return a


def _dilate(mask: np.ndarray, width: int) -> np.ndarray:
    """``mask`` grown by ``width`` cells in every direction, diagonals included (a square ring)."""
    out = mask.copy()
    width = min(width, max(mask.shape, default=0))  # (a wider ring covers the grid all the same)
    for axis in range(mask.ndim):
        for _ in range(width):
            grown = out.copy()
            lo = [slice(None)] * mask.ndim
            hi = [slice(None)] * mask.ndim
            lo[axis], hi[axis] = slice(None, -1), slice(1, None)
            grown[tuple(lo)] |= out[tuple(hi)]
            grown[tuple(hi)] |= out[tuple(lo)]
            out = grown
    return out


def cell_class(fli: np.ndarray, status: np.ndarray, threshold: float) -> np.ndarray:
    """REGULAR / CHAOTIC for orbits that ran to the end, ENDED + status for the others,
    UNKNOWN where nothing is known (status NOT_RUN)."""
    status = np.asarray(status)
    ok = status == int(Status.OK)
    with np.errstate(invalid="ignore"):
        chaotic = np.asarray(fli) >= threshold
    return np.where(status == NOT_RUN, UNKNOWN, np.where(ok, np.where(chaotic, CHAOTIC, REGULAR), ENDED + status))


def flags(refine: Refine, fli: np.ndarray, sup_fli: np.ndarray, status: np.ndarray, threshold: float,
          first_passage: bool = False, before: np.ndarray | None = None) -> np.ndarray:
    """The cells of a level's picture that are refined (module doc), as a boolean array. With
    ``first_passage`` (orbits stopped when the FLI reached the threshold) a chaotic cell's FLI is
    the threshold by construction, so only regular cells count as near it. ``before``: the score at
    the last checkpoint before the end (``refine.unsettled``; NaN where unknown)."""
    cls = cell_class(fli, status, threshold)
    out = np.zeros(cls.shape, dtype=bool)
    for axis in range(cls.ndim):
        a = [slice(None)] * cls.ndim
        b = [slice(None)] * cls.ndim
        a[axis], b[axis] = slice(None, -1), slice(1, None)
        differ = (cls[tuple(a)] != cls[tuple(b)]) & (cls[tuple(a)] != UNKNOWN) & (cls[tuple(b)] != UNKNOWN)
        out[tuple(a)] |= differ
        out[tuple(b)] |= differ
    ok = np.asarray(status) == int(Status.OK)
    with np.errstate(invalid="ignore"):
        near = ok & (np.abs(np.asarray(fli) - threshold) < refine.near)
        if first_passage:
            near &= np.asarray(fli) < threshold
        borderline = ok & np.isfinite(sup_fli) & ((np.asarray(sup_fli) >= threshold) != (np.asarray(fli) >= threshold))
        if before is not None:
            before = np.asarray(before)
            borderline |= ok & np.isfinite(before) & np.isfinite(fli) & ((before >= threshold) != (np.asarray(fli) >= threshold))
    return _dilate(out | near | borderline, refine.guard)


class Refiner:
    """The level-by-level state of a refined map: what each fine point holds and at which level
    it was computed; ``orbits_for(level)`` says which orbits that level computes."""

    def __init__(self, refine: Refine, threshold: float, first_passage: bool = False):
        self.refine, self.threshold, self.first_passage = refine, float(threshold), bool(first_passage)
        n = int(np.prod(refine.fine_shape))
        self.level = np.full(n, -1, dtype=np.int64)
        self.fli = np.full(n, np.nan)
        self.sup_fli = np.full(n, np.nan)
        self.status = np.full(n, NOT_RUN, dtype=np.int64)
        self.before = np.full(n, np.nan) if refine.unsettled else None  # (the score at the last checkpoint)

    def add(self, orbits, level: int, fli, sup_fli, status, before=None) -> None:
        """Record computed orbits (flat fine indices) of ``level``; ``before``: their scores at the
        last checkpoint before the end, where ``refine.unsettled`` asks for them."""
        orbits = np.asarray(orbits, dtype=np.int64)
        self.level[orbits] = level
        self.fli[orbits], self.sup_fli[orbits], self.status[orbits] = fli, sup_fli, status
        if self.before is not None:
            if before is None:
                raise ValueError("refine.unsettled: the scores at the last checkpoint are needed")
            self.before[orbits] = before

    def sources(self, level: int, upto: int | None = None) -> np.ndarray:
        """Per cell of ``level`` (shaped as the level): the fine index whose orbit its picture shows,
        counting only orbits computed at levels <= ``upto`` (default ``level``); -1 where none."""
        return fill_sources(self.refine, self.level, level, level if upto is None else upto)

    def orbits_for(self, level: int) -> np.ndarray:
        """The flat fine indices that ``level`` computes, sorted: every point of level 0; at level
        l > 0 the points of the children of the cells of level l - 1 that are refined, not yet computed."""
        if level == 0:
            return np.sort(self.refine.points(0).ravel())
        src = self.sources(level - 1)
        take = np.where(src >= 0, src, 0)
        known = src >= 0
        fli = np.where(known, self.fli[take], np.nan)
        sup = np.where(known, self.sup_fli[take], np.nan)
        status = np.where(known, self.status[take], NOT_RUN)
        before = None if self.before is None else np.where(known, self.before[take], np.nan)
        refined = _upsample(flags(self.refine, fli, sup, status, self.threshold, self.first_passage, before))
        pts = self.refine.points(level)[refined]
        return np.sort(pts[self.level[pts] < 0])


def fill_sources(refine: Refine, computed_level: np.ndarray, level: int, upto: int) -> np.ndarray:
    """The picture of ``level`` as fine indices (shaped as the level): a cell shows its own point
    where that was computed at a level <= ``upto``, else its parent's picture; -1 where none."""
    pts = refine.points(0)
    lv = computed_level[pts]
    src = np.where((lv >= 0) & (lv <= upto), pts, -1)
    for lev in range(1, level + 1):
        pts = refine.points(lev)
        lv = computed_level[pts]
        src = np.where((lv >= 0) & (lv <= upto), pts, _upsample(src))
    return src


def fill(refine: Refine, arrays: dict, present: np.ndarray, computed_level: np.ndarray,
         grid_columns: dict) -> tuple[dict, np.ndarray, np.ndarray]:
    """The full-resolution map of a refined journal: (arrays with every cell's values, ``present``:
    the cells that show an orbit, ``level``: the level at which the orbit a cell shows was computed,
    -1 where none). ``grid_columns`` ({name: (N,) values}) keep each cell's own coordinates."""
    level_of = np.where(present, computed_level, -1)
    src = fill_sources(refine, level_of, refine.levels, refine.levels).ravel()
    have = src >= 0
    take = np.where(have, src, 0)
    out = {}
    for key, values in arrays.items():
        filled = values[take]
        mask = have.reshape(-1, *([1] * (values.ndim - 1)))  # ((N, K) arrays too: readings at checkpoints)
        out[key] = np.where(mask, filled, values)  # cells without a source keep their "not present" values
    out.update(grid_columns)
    return out, have, np.where(have, level_of[take], -1)
