"""Launching a batch kernel: the CPU thread mapping and the launch loop.

Taichi 1.7 on the CPU hands each thread blocks of ``BLOCK`` = 512 consecutive iterations of a
parallel loop (and ignores ``ti.loop_config(block_dim=...)``), so a batch of <= 512 orbits on
``range(n)`` would run on one thread. Spread kernels loop over BLOCK * n_blocks iterations and
map iteration j to orbit ``orbit_of(j, n_blocks)``; ``blocks_for`` picks n_blocks so that every
thread gets work. Each launch advances every live orbit by up to ``n_launch`` steps, sized to
about ``LAUNCH_WORK`` orbit-steps per thread (launch overhead is ~0.1 ms). Around each launch the
live orbits are packed by groups of W lanes (``pad_order``, ``group``: one W-vector per group and
quantity, the layout the kernels read) and written back (``unpack``).
"""
from __future__ import annotations

import math
from typing import Callable

import numpy as np

from ..system import Status

#: Consecutive iterations Taichi's CPU backend gives one thread at a time.
BLOCK = 512
#: The most steps an orbit can count (the kernels' step counters are 64-bit; 2^62 leaves room to add).
MAX_STEPS = 2**62
#: Orbit-steps per thread handed to one kernel launch (about a second of work).
LAUNCH_WORK = 4_000_000


def blocks_for(n: int, threads: int) -> int:
    """Blocks of 512 iterations to spread n orbits over: enough for every orbit, and at
    least 4 per thread (for balance) when there are that many orbits."""
    return max(-(-n // BLOCK), min(n, 4 * threads))


def orbit_of(j, n_blocks: int):
    """The orbit that iteration j of a spread kernel handles: (j % 512) * n_blocks + j // 512
    (values >= n are idle iterations)."""
    return (np.asarray(j) % BLOCK) * n_blocks + np.asarray(j) // BLOCK


#: The most steps of one launch: orbits that end (captures, proper time, the FLI threshold) free
#: their lanes at the next launch, so launches stay short enough to repack often.
MAX_LAUNCH_STEPS = 20_000


def launch_steps(n_live: int, threads: int, work_per_step: int) -> int:
    """Steps per launch: about LAUNCH_WORK orbit-steps per thread, at least 1000 and at most
    MAX_LAUNCH_STEPS."""
    return int(min(MAX_LAUNCH_STEPS, max(1000, LAUNCH_WORK * threads // (n_live * work_per_step))))


def pad_order(order: np.ndarray, lanes: int) -> np.ndarray:
    """``order`` padded to whole groups of ``lanes`` by repeating its last orbit."""
    n_pad = -(-order.size // lanes) * lanes - order.size
    return np.concatenate([order, np.full(n_pad, order[-1], order.dtype)]) if n_pad else order


def group(x: np.ndarray, lanes: int) -> np.ndarray:
    """Rows x (n, ...) (n a multiple of ``lanes``) by groups of ``lanes`` orbits, as the kernels
    read them: (n / lanes, ..., lanes), the lanes last (one W-vector per group and component);
    x itself for one lane. A 1-row x that is not per orbit (a dummy) becomes (1, ..., lanes)."""
    if lanes == 1:
        return np.ascontiguousarray(x)
    if x.shape[0] % lanes:
        return np.zeros((1, *x.shape[1:], lanes), x.dtype)
    return np.ascontiguousarray(np.moveaxis(x.reshape(x.shape[0] // lanes, lanes, *x.shape[1:]), 1, -1))


def unpack(values: np.ndarray, order: np.ndarray, grouped: np.ndarray) -> None:
    """values[order] <- the first len(order) orbits of ``group``'s layout (the padding is dropped)."""
    x = grouped if grouped.ndim == values.ndim else np.moveaxis(grouped, -1, 1).reshape(-1, *values.shape[1:])
    values[order] = x[:order.size]


def run_launches(launch: Callable[[int, np.ndarray], None], status: np.ndarray, steps: np.ndarray,
                 target: np.ndarray, threads: int, work_per_step: int, report: Callable[[], None] | None = None) -> None:
    """Call ``launch(n_launch, order)`` until no orbit is live (status ok and steps < target; the
    kernel updates the arrays in place), ``order`` the indices of the live orbits: each launch
    packs the live orbits together, so a lane whose orbit ended takes another orbit at the next
    launch instead of idling (the lane refill); ``report()`` after every launch."""
    while True:
        order = np.flatnonzero((status == Status.OK) & (steps < target)).astype(np.int32)
        if order.size == 0:
            return
        launch(launch_steps(int(order.size), threads, work_per_step), order)
        if report is not None:
            report()


#: A span within this fraction of a whole number of steps is that number of steps (``whole_steps``).
STEP_TOLERANCE = 1e-12


def whole_steps(span: float, step: float) -> int:
    """The steps that cover ``span`` (>= 0) at ``step``: span/|step| rounded up, at least one for a
    span > 0. A ratio within a relative ``STEP_TOLERANCE`` of a whole number is that number: the
    division's rounding (1.1/0.1 = 11.000000000000002) adds no step, while a span truly past a
    whole number of steps (4.000000001 at step 4: 1 + 2.5e-10) gets the step that covers it."""
    ratio = span / abs(step)
    near = round(ratio)
    n = near if near > 0 and abs(ratio - near) <= STEP_TOLERANCE * near else math.ceil(ratio)
    return max(n, 1) if span > 0 else n
