"""The Poincare section as a small configuration object, and the points it collects."""
from __future__ import annotations

import dataclasses
import math

import numpy as np

from .errors import NonschwError

#: Columns of a stored section point.
POINT_COLS = ("r", "p_r", "w", "tau", "dJ", "theta", "p_theta")


@dataclasses.dataclass(frozen=True, kw_only=True)
class Section:
    """The surface theta = ``theta`` crossed in ``direction`` (+1: theta increasing, i.e.
    p_theta > 0, the paper's choice; -1: decreasing).

    Each crossing found between two steps is refined onto the plane by re-stepping from the
    last state before it with a fractional step e in (0, sigma), solved for by the Illinois
    (regula falsi) iteration on theta(e) - theta_s until |theta - theta_s| <= ``tol`` (at most
    ``max_iter`` steps). Up to ``capacity`` points are kept per orbit; further crossings are
    counted as overflow, never silently dropped.
    """

    theta: float = math.pi / 2
    direction: int = 1
    capacity: int = 4096
    tol: float = 1e-12
    max_iter: int = 60

    def __post_init__(self) -> None:
        if not (0.0 < float(self.theta) < math.pi):
            raise NonschwError(f"section theta = {self.theta!r} must lie in (0, pi)")
        if self.direction not in (1, -1):
            raise NonschwError(f"section direction = {self.direction!r} must be +1 or -1")
        if int(self.capacity) < 1:
            raise NonschwError(f"section capacity = {self.capacity!r} must be >= 1")
        if not (0.0 < float(self.tol) <= 1e-6):
            raise NonschwError(f"section tol = {self.tol!r} must be in (0, 1e-6]")
        if int(self.max_iter) < 1:
            raise NonschwError(f"section max_iter = {self.max_iter!r} must be >= 1")


@dataclasses.dataclass(frozen=True)
class SectionPoints:
    """Points of every orbit: ``data`` (N, capacity, 7) in ``POINT_COLS`` order (NaN padded),
    ``crossings`` (N,) found, ``count`` (N,) stored = min(crossings, capacity),
    ``overflow`` (N,) = crossings - count."""

    data: np.ndarray
    crossings: np.ndarray

    @property
    def count(self) -> np.ndarray:
        return np.minimum(self.crossings, self.data.shape[1])

    @property
    def overflow(self) -> np.ndarray:
        return self.crossings - self.count

    def column(self, name: str) -> np.ndarray:
        return self.data[:, :, POINT_COLS.index(name)]

    def points(self, i: int) -> dict[str, np.ndarray]:
        """The stored points of orbit ``i`` as a dict of 1-D arrays."""
        m = int(self.count[i])
        return {name: self.data[i, :m, c].copy() for c, name in enumerate(POINT_COLS)}
