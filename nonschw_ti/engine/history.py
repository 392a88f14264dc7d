"""The strided history of an orbit: a row (w, tau, dJ, r, theta, p_r, p_theta, FLI, MEGNO) every
``stride`` steps (or each time tau passes a multiple of ``dtau``) and at the orbit's last step,
into a per-orbit buffer of fixed capacity. Row 0 is the start; unused rows stay NaN."""

import numpy as np

from .._taichi import ti

#: Columns of a history row (``OrbitResult.history``).
HISTORY_COLS = ("w", "tau", "dJ", "r", "theta", "p_r", "p_theta", "fli", "megno")


def make_hooks(carrier_hooks, has_fli: bool, has_megno: bool):
    """(due, write): whether step k is recorded, and the ti.func writing its row."""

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
            if ti.static(has_fli):
                hist[i, m, 7] = carrier_hooks.fli(acc)
            if ti.static(has_megno):
                hist[i, m, 8] = carrier_hooks.megno(acc, k)
            hist_count[i] = m + 1

    return due, write


def allocate(samples: int | None, state: np.ndarray, dj0: np.ndarray, status: np.ndarray, target: np.ndarray,
             tau_end: np.ndarray, proper_time: bool, has_fli: bool) -> dict:
    """The kernel's history buffers: about ``samples`` rows per orbit plus the start and the last
    step (dummies of size 1 without samples). In proper time, a row each time tau passes a
    multiple of max(tau_end) / samples."""
    if samples is None:
        return {"hist": np.zeros((1, 1, len(HISTORY_COLS))), "hist_count": np.zeros(1, np.int32), "stride": 1,
                "dtau": 0.0}
    n = state.shape[0]
    if not proper_time:
        stride, dtau = max(1, -(-int(target.max(initial=0)) // samples)), 0.0
        cap = int(target.max(initial=0)) // stride + 2  # start, strided rows, last step
    else:
        stride, dtau = 1, float(tau_end.max()) / samples
        cap = samples + 3
    hist = np.full((n, cap, len(HISTORY_COLS)), np.nan)
    hist[:, 0, 0] = 0.0
    hist[:, 0, 1] = state[:, 4]
    hist[:, 0, 2] = dj0
    hist[:, 0, 3:7] = state[:, :4]
    if has_fli:
        hist[:, 0, 7] = 0.0
    ok = status == 0
    hist[~ok] = np.nan
    return {"hist": hist, "hist_count": np.where(ok, 1, 0).astype(np.int32), "stride": stride, "dtau": dtau}
