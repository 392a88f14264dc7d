"""Reading the indicators: the paper's threshold classification and, along a 1-D scan, where
the classification changes (plain NumPy, on stored or fresh results).

The paper reads an orbit as chaotic when FLI >= 6 at w = 2e6 (S4, sigma = 4; Zhang, Zhou, Liu
& Wu, Universe 7, 488 (2021)).
"""
from __future__ import annotations

import numpy as np

from ..system import Status
from .contract import FLI

#: The paper's reading: FLI >= 6 at w = 2e6 (S4, sigma = 4) means chaotic (the FLI's declared threshold).
FLI_THRESHOLD = FLI.threshold


def classify(fli: np.ndarray, threshold: float = FLI_THRESHOLD) -> np.ndarray:
    """'chaotic' where FLI >= threshold, 'regular' below, 'n/a' where the FLI is NaN (the FLI's
    declared reading, ``Output.read``)."""
    return FLI.read(fli, threshold)


def transitions(axis_name: str, values, fli: np.ndarray, status: np.ndarray, threshold: float,
                sup_fli: np.ndarray | None = None) -> list[dict]:
    """Where the classification (FLI >= threshold) changes between neighbouring classified
    points of a 1-D scan: [{"axis", "between": [a, b], "to": "chaotic" | "regular"}]. With a
    sup-FLI, borderline points (``reading``) are left out of the neighbours and each transition
    says whether a borderline point lies inside its bracket ("borderline": true)."""
    read = reading(fli, sup_fli, threshold)
    good = np.flatnonzero((np.asarray(status) == Status.OK) & np.isfinite(fli) & (read != "borderline"))
    out = []
    for a, b in zip(good[:-1], good[1:]):
        ca, cb = fli[a] >= threshold, fli[b] >= threshold
        if ca != cb:
            row = {"axis": axis_name, "between": [values[a], values[b]], "to": "chaotic" if cb else "regular"}
            if sup_fli is not None and np.isfinite(np.asarray(sup_fli, dtype=np.float64)).any():
                row["borderline"] = bool(np.any(read[a + 1:b] == "borderline"))
            out.append(row)
    return out


def reading(fli: np.ndarray, sup_fli: np.ndarray | None, threshold: float = FLI_THRESHOLD) -> np.ndarray:
    """The robust reading: 'chaotic' / 'regular' where the paper's instantaneous FLI and the
    sup-FLI agree, 'borderline' where they fall on opposite sides of the threshold, 'n/a' where
    the FLI is NaN. Without a sup-FLI (journals of 0.1: NaN), the instantaneous reading."""
    inst = classify(fli, threshold)
    if sup_fli is None:
        return inst
    sup = np.asarray(sup_fli, dtype=np.float64)
    disagree = np.isfinite(sup) & (inst != "n/a") & ((sup >= threshold) != (np.asarray(fli) >= threshold))
    return np.where(disagree, "borderline", inst)
