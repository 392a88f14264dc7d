"""The strided history of an orbit: a row (w, tau, dJ, r, theta, p_r, p_theta, FLI, MEGNO, and
the values so far of the run's newer outputs declared with a history column) every ``stride``
steps (or each time tau passes a multiple of ``dtau``) and at the orbit's last step, into a
per-orbit buffer of fixed capacity. Row 0 is the start (FLI 0, the newer outputs NaN); unused
rows stay NaN."""

import numpy as np

from .._taichi import ti
from ..indicators import LEGACY_FIELDS
from ..system import Status

#: The columns of the orbit itself, first in every row.
ORBIT_COLS = ("w", "tau", "dJ", "r", "theta", "p_r", "p_theta")
#: The state's columns in a row, in the state's order, by the names the kernels give them (the
#: paper's metric's; another system's columns in the same places: ``engine.driver._named_by``).
STATE_COLS = ("r", "theta", "p_r", "p_theta", "tau")
#: Columns every history has (those of 0.1 and 0.2; ``OrbitResult.history``): NaN where the run
#: has no such output.
HISTORY_COLS = ORBIT_COLS + ("fli", "megno")


def columns(rows) -> tuple[str, ...]:
    """A run's history columns: HISTORY_COLS, then the newer outputs with a history column of
    its indicator ``rows`` (carrier and observers), in order."""
    return HISTORY_COLS + tuple(o.name for row in rows for o in row.history_outputs
                                if o.field not in LEGACY_FIELDS and o.name not in HISTORY_COLS)


def make_hooks(layout, hooks, cols: tuple[str, ...]):
    """(due, write): whether step k is recorded, and the ti.func writing its row; ``layout`` the
    [(row, first column)] of the run's indicators and ``hooks`` theirs, ``cols`` ``columns``."""
    writers = tuple((h.history, tuple(cols.index(o.name) for o in row.history_outputs))
                    for (row, _), h in zip(layout, hooks) if row.history_outputs)

    @ti.func
    def due(i: ti.i32, y: ti.template(), k: ti.i64, reached: ti.i32, target: ti.i64,
            hist_count: ti.template(), stride: ti.i64, dtau: ti.f64) -> ti.i32:
        record = 0
        if dtau > 0.0:
            if y[4] >= ti.cast(hist_count[i], ti.f64) * dtau or reached != 0:
                record = 1
        elif k % stride == 0 or k == target:
            record = 1
        return record

    @ti.func
    def write(i: ti.i32, hist: ti.template(), hist_count: ti.template(), k: ti.i64, s: ti.f64, y: ti.template(),
              dj: ti.f64, acc: ti.template()):
        m = hist_count[i]
        if m < hist.shape[1]:
            hist[i, m, 0] = ti.cast(k, ti.f64) * s
            hist[i, m, 1] = y[4]
            hist[i, m, 2] = dj
            for c in ti.static(range(4)):
                hist[i, m, 3 + c] = y[c]
            for j in ti.static(range(len(writers))):
                values = writers[j][0](acc, k, s)
                for c in ti.static(range(len(writers[j][1]))):
                    hist[i, m, writers[j][1][c]] = values[c]
            hist_count[i] = m + 1

    return due, write


def allocate(samples: int | None, state: np.ndarray, dj0: np.ndarray, status: np.ndarray, target: np.ndarray,
             tau_end: np.ndarray, proper_time: bool, has_fli: bool, width: int = len(HISTORY_COLS)) -> dict:
    """The kernel's history buffers of ``width`` columns (``columns``): about ``samples`` rows
    per orbit plus the start and the last step (dummies of size 1 without samples). In proper
    time, a row each time tau passes a multiple of max(tau_end) / samples."""
    if samples is None:
        return {"hist": np.zeros((1, 1, width)), "hist_count": np.zeros(1, np.int32), "stride": 1, "dtau": 0.0}
    n = state.shape[0]
    if not proper_time:
        stride, dtau = max(1, -(-int(target.max(initial=0)) // samples)), 0.0
        cap = int(target.max(initial=0)) // stride + 2  # start, strided rows, last step
    else:
        stride, dtau = 1, float(tau_end.max()) / samples
        cap = samples + 3
    hist = np.full((n, cap, width), np.nan)
    hist[:, 0, 0] = 0.0
    hist[:, 0, 1] = state[:, 4]
    hist[:, 0, 2] = dj0
    hist[:, 0, 3:7] = state[:, :4]
    if has_fli:
        hist[:, 0, 7] = 0.0
    ok = status == Status.OK
    hist[~ok] = np.nan
    return {"hist": hist, "hist_count": np.where(ok, 1, 0).astype(np.int32), "stride": stride, "dtau": dtau}
