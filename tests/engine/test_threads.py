"""Small batches use every core (Taichi 1.7 CPU hands each thread blocks of 512 iterations)."""
import time

import numpy as np
import pytest

from nonschw_ti import integrate
from nonschw_ti.engine import runtime
from nonschw_ti.engine.batch import blocks_for as _n_blocks

from conftest import FIG6A


def test_block_mapping_covers_every_orbit_once():
    for n, threads in [(1, 2), (2, 2), (8, 2), (513, 2), (4096, 16), (5000, 1)]:
        nb = _n_blocks(n, threads)
        j = np.arange(512 * nb)
        orbit = (j % 512) * nb + j // 512
        assert np.array_equal(np.sort(orbit), np.arange(512 * nb))
        blocks_used = np.unique(j[orbit < n] // 512)
        assert blocks_used.size >= min(n, threads)


@pytest.mark.skipif(runtime.default_threads() < 2, reason="needs a machine with more than one core")
def test_eight_heavy_orbits_use_more_than_one_core():
    threads = runtime.default_threads()
    assert runtime.describe()["threads"] == threads
    q = np.linspace(5e-4, 1.2e-3, 8)
    integrate(FIG6A, r0=70.0, vary={"Q": q}, step=4.0, until=400.0)  # compile outside the timing
    ratios = []
    for _ in range(3):  # best of three: other processes on a shared machine can steal a core
        c0, t0 = time.process_time(), time.perf_counter()
        res = integrate(FIG6A, r0=70.0, vary={"Q": q}, step=4.0, until=1.6e6)
        cpu, wall = time.process_time() - c0, time.perf_counter() - t0
        assert (res.steps == 400_000).all()
        ratios.append(cpu / wall)
    # CPU time counts every thread of the process: one busy thread gives cpu/wall ~ 1
    assert max(ratios) > 1.0 + 0.5 * (min(threads, 8) - 1) / (min(threads, 8)), ratios
