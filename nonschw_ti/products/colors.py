"""The colour scale of FLI maps, one for the matplotlib map (``plots.map_plot``) and the rerun
map image (``recording.build_recording``).

A map is read against its threshold, so the scale is a diverging one centred there: white at
the threshold, blue below (regular), red above (chaotic). It runs from ``threshold - s`` to
``threshold + 2 s`` with ``s = |threshold|`` (0 .. 18 for the paper's threshold 6) and is
clipped beyond: a chaotic orbit at FLI 190 is as red as one at 18, so the values near the
threshold, where orbits change character, keep the colours. Orbits without an FLI (status not
ok) are grey, one shade per status (``status_grey``), so a map shows three classes: regular,
chaotic and ended (captured, escaped, ...). Cells of a refined map that show a coarser cell's
orbit are marked lightly (``FILLED``) over the picture, not instead of it.
"""
from __future__ import annotations

import dataclasses

import numpy as np

#: The diverging colour map (matplotlib name): blue, white, red.
CMAP = "RdBu_r"
#: The colour of orbits without an FLI (RGBA).
MISSING = (0.6, 0.6, 0.6, 1.0)
#: The scale reaches this many threshold-widths above the threshold (and one below).
ABOVE = 2.0
#: The grey of the orbits that ended before the end of the run, by status label; other statuses
#: (forbidden, invalid, non-finite: never started or broken) take MISSING.
STATUS_GREYS = {"captured": ("dark grey", (0.33, 0.33, 0.33, 1.0)), "escaped": ("light grey", (0.8, 0.8, 0.8, 1.0)),
                "axis": ("mid grey", (0.5, 0.5, 0.5, 1.0))}
#: The overlay of the filled cells of a refined map (RGBA): light, over the picture.
FILLED = (1.0, 1.0, 1.0, 0.35)


def status_grey(label: str) -> tuple:
    """The grey (RGBA) of cells whose orbit ended with status ``label`` (``system.Status.label``)."""
    return STATUS_GREYS.get(label, ("grey", MISSING))[1]


def status_grey_name(label: str) -> str:
    """The grey of ``status_grey`` in words ("dark grey", ...)."""
    return STATUS_GREYS.get(label, ("grey", MISSING))[0]


@dataclasses.dataclass(frozen=True)
class FliScale:
    """A piecewise-linear scale: vmin -> 0, centre -> 1/2, vmax -> 1 of the colour map, clipped."""

    vmin: float
    centre: float
    vmax: float
    cmap: str = CMAP

    @property
    def label(self) -> str:
        """What the colour bar says: the centre and where the colours are clipped."""
        return f"white at the threshold {self.centre:g}, clipped at {self.vmin:g} and {self.vmax:g}"

    @property
    def description(self) -> str:
        return f"{self.vmin:g} .. {self.vmax:g} ({self.cmap} centred on the threshold {self.centre:g}, clipped)"

    def fractions(self, values) -> np.ndarray:
        """The position of each value in the colour map, in [0, 1] (NaN stays NaN)."""
        values = np.asarray(values, dtype=np.float64)
        return np.interp(values, [self.vmin, self.centre, self.vmax], [0.0, 0.5, 1.0])

    def colormap(self):
        """The matplotlib colour map, grey for missing values."""
        from matplotlib import colormaps

        return colormaps[self.cmap].with_extremes(bad=MISSING)

    def norm(self):
        """The matplotlib norm matching ``fractions`` (for pcolormesh and the colour bar)."""
        from matplotlib.colors import TwoSlopeNorm

        return TwoSlopeNorm(vcenter=self.centre, vmin=self.vmin, vmax=self.vmax)

    def rgb(self, values, status=None) -> np.ndarray:
        """An RGB uint8 image of ``values`` (grey where NaN: by ``status``, the codes of
        ``system.Status``, where given)."""
        from matplotlib import colormaps

        from ..system import Status

        values = np.asarray(values, dtype=np.float64)
        rgba = colormaps[self.cmap](np.nan_to_num(self.fractions(values), nan=0.0))
        rgba[np.isnan(values)] = MISSING
        if status is not None:
            status = np.asarray(status)
            for s in Status:
                rgba[np.isnan(values) & (status == int(s))] = status_grey(s.label)
        return (rgba[..., :3] * 255).round().astype(np.uint8)


def fli_scale(threshold: float) -> FliScale:
    """The scale of an FLI map read against ``threshold``."""
    threshold = float(threshold)
    span = abs(threshold) or 1.0
    return FliScale(vmin=threshold - span, centre=threshold, vmax=threshold + ABOVE * span)
