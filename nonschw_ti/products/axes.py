"""The plot frames of the rerun recordings: nice limits and ticks, a frame with tick labels and
axis names, a legend, and the view's bounds.

rerun's 2-D views draw both axes on one scale and without ticks, so a plot is a ``Transform3D``
scale on the plot's entity (the data keep their own values: hovering a point shows them) and a
frame logged beside the data (``log_frame``).
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np

from .._children import set_own_default

INK = (0, 0, 0)
#: The size of a plot's frame in the view, in scene units (width, height) of 1-D scans.
SCAN_SIZE = (1000.0, 600.0)


def _rr():
    """rerun and its blueprint module, imported on first use (about 0.8 s). rerun's own log lines
    (a failed write prints several) are off unless RUST_LOG asks for them: its errors reach us as
    exceptions, reported in one line."""
    set_own_default("RUST_LOG", "off")
    import rerun as rr
    import rerun.blueprint as rrb

    return rr, rrb



def nice(x: float, *, up: bool = False) -> float:
    """1, 2 or 5 times a power of ten: the nearest to ``x`` (in log), or the smallest >= x (``up``)."""
    e = math.floor(math.log10(x))
    f = x / 10.0 ** e
    m = next(m for m in (1, 2, 5, 10) if m >= f * (1 - 1e-9)) if up else min((1, 2, 5, 10),
                                                                             key=lambda m: abs(math.log(m / f)))
    return m * 10.0 ** e


def limits(lo: float, hi: float, n: int = 5) -> tuple[float, float, list[float]]:
    """Nice limits enclosing [lo, hi] and the ticks between them (about ``n`` steps)."""
    if not (math.isfinite(lo) and math.isfinite(hi)):
        lo, hi = 0.0, 1.0
    if hi <= lo:
        d = abs(lo) * 0.1 or 1.0
        lo, hi = lo - d, hi + d
    step = nice((hi - lo) / n, up=True)
    k0, k1 = math.floor(lo / step + 1e-9), math.ceil(hi / step - 1e-9)
    ticks = [float(f"{k * step:.12g}") for k in range(k0, k1 + 1)]
    return ticks[0], ticks[-1], ticks


def fmt(v: float) -> str:
    """A tick label: 0.0006, 1.2e-5, 200 (no -0, no e-05)."""
    text = f"{float(f'{v:.6g}'):g}".replace("e-0", "e-").replace("e+0", "e").replace("e+", "e")
    return "0" if text in ("-0", "0") else text


@dataclasses.dataclass(frozen=True)
class Frame:
    """A plot's frame in data coordinates, drawn in a 2-D view scaled by (sx, sy) (y upwards)."""

    x0: float
    x1: float
    y0: float
    y1: float
    sx: float
    sy: float
    xticks: tuple
    yticks: tuple

    @classmethod
    def around(cls, x, y, size=SCAN_SIZE, *, sx=None, sy=None) -> "Frame":
        x0, x1, xt = limits(float(np.min(x)), float(np.max(x)))
        y0, y1, yt = limits(float(np.min(y)), float(np.max(y)))
        return cls(x0, x1, y0, y1, sx or size[0] / (x1 - x0), sy or size[1] / (y1 - y0), tuple(xt), tuple(yt))

    @property
    def size(self) -> float:
        """The frame's larger side in scene units (offsets are fractions of it)."""
        return max((self.x1 - self.x0) * self.sx, (self.y1 - self.y0) * self.sy)

    def dx(self, f: float) -> float:
        return f * self.size / self.sx

    def dy(self, f: float) -> float:
        return f * self.size / self.sy

    def bounds(self, rrb, *, left=0.13, right=0.04, bottom=0.12, top=0.06):
        """The view's visual bounds (scene coordinates: y is -sy * data y)."""
        s = self.size
        return rrb.VisualBounds2D(x_range=[self.x0 * self.sx - left * s, self.x1 * self.sx + right * s],
                                  y_range=[-self.y1 * self.sy - top * s, -self.y0 * self.sy + bottom * s])


def log_frame(rec, path: str, fr: Frame, xlabel: str, ylabel: str) -> None:
    """At ``path``: the transform (sx, -sy); ``path/frame``, the box and its tick marks;
    ``path/labels``, the tick labels and the axis names."""
    rr, _ = _rr()
    rec.log(path, rr.Transform3D(scale=[fr.sx, -fr.sy, 1.0]), static=True)
    box = [[fr.x0, fr.y0], [fr.x1, fr.y0], [fr.x1, fr.y1], [fr.x0, fr.y1], [fr.x0, fr.y0]]
    marks = ([[[x, fr.y0], [x, fr.y0 + fr.dy(0.015)]] for x in fr.xticks]
             + [[[fr.x0, y], [fr.x0 + fr.dx(0.015), y]] for y in fr.yticks])
    rec.log(f"{path}/frame", rr.LineStrips2D([box, *marks], radii=-0.75, colors=[INK]), static=True)
    pos = ([[x, fr.y0 - fr.dy(0.012)] for x in fr.xticks]
           + [[fr.x0 - fr.dx(0.055), y + fr.dy(0.018)] for y in fr.yticks]
           + [[0.5 * (fr.x0 + fr.x1), fr.y0 - fr.dy(0.065)], [fr.x0, fr.y1 + fr.dy(0.05)]])
    labels = [fmt(x) for x in fr.xticks] + [fmt(y) for y in fr.yticks] + [xlabel, ylabel]
    rec.log(f"{path}/labels", rr.Points2D(pos, radii=0.0, colors=[INK], labels=labels, show_labels=True),
            static=True)


def log_legend(rec, path: str, fr: Frame, entries: list[tuple[str, tuple]]) -> None:
    """``path/legend``: a coloured dot and its label per entry, in a column right of the frame."""
    rr, _ = _rr()
    if not entries:
        return
    pos = [[fr.x1 + fr.dx(0.1), fr.y1 - fr.dy(0.03 + 0.07 * i)] for i in range(len(entries))]
    rec.log(f"{path}/legend", rr.Points2D(pos, radii=-4.0, colors=[c for _, c in entries],
                                          labels=[t for t, _ in entries], show_labels=True), static=True)
