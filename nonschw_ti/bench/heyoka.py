"""heyoka as a peer: the two-particle FLI of the fig06a points with heyoka's batch-mode Taylor
integrator (the ``peer`` extra; heyoka is optional and imported only here).

The system is the one our kernels integrate: the time-transformed Hamiltonian

    K = (1 + h) (H + p0),    p0 = 1/2,    d tau = (1 + h) dw,    h = k0 + k1/r + k2/r^2 + k3/r^3

with H of (H1) (``nonschw_ti.systems.deformed_schwarzschild.hamiltonian``), in the new time w.
Hamilton's equations of K are built symbolically (``hy.diff``) with the seven constants (E, L, Q,
k0, k1, k2, k3) as runtime parameters ``hy.par[0..6]``, so one compiled integrator serves every
point. Each batch lane carries 8 variables: the orbit (r, theta, p_r, p_theta) and its neighbour;
tau is not needed (the run ends at a fixed w).

The two-particle rule is ours (``indicators.two_particle``): d is the Euclidean distance in
(r, theta, p_r, p_theta); once d >= 0.1, log10(d/d0) is accumulated and the neighbour is pulled
back along the separation to d0; FLI = accumulated + log10(d/d0). Our kernels test d after every
step (sigma = 4); here it is tested at the end of every chunk of ``CHUNK_W`` in w (heyoka's own
steps are ~20-180 in w, ~70 on average at tol 1e-12). The accumulated sum is exact whenever the
pull-back happens (the logs add up), so the chunk only matters through how far past 0.1 the
separation may grow before it is pulled back: at the fig06a rates (FLI ~ 40 over w = 2e6, i.e.
~2e-5 decades per unit w) a chunk of 1000 lets d overshoot 0.1 by ~5 %, still in the linear
regime. Each chunk costs a Python round trip (~0.15 ms: the distance, the pull-back, H) and cuts
heyoka's last step short. Measured on one 4-lane batch to w = 2e6 at tol 1e-12, relative to the
wall time at chunk 1000 (0.84 s, of which ~35 % is that Python): chunk 100: 4.3x, 250: 2.1x,
2000: 0.72x, 4000: 0.59x. The regular orbits' FLIs agree to 0.015 across these chunks; the
chaotic ones take other values of the same size (34..55 at Q = 1e-3 and 1.2e-3), far above 6,
because a pull-back at another moment starts another neighbour.
|H + 1/2| of the orbit is evaluated at every chunk boundary.

Points run in lanes of ``hy.recommended_simd_size()``, the lanes in one process per core
(``multiprocessing``, spawn), each process compiling its own integrator (from heyoka's disk
cache, which the parent fills first in a private temporary folder: that first build is the cold
compile time).
"""
import math
import multiprocessing
import os
import queue as _queue
import tempfile
import threading
import time
import traceback

import numpy as np

from ..errors import install_hint
from ..system import Status
from ..systems.deformed_schwarzschild import hamiltonian

#: How to install the optional peer.
INSTALL_HINT = install_hint("peer")
#: The peers ``bench --peer`` can run (this module's one).
PEERS = ("heyoka",)
#: w between two distance checks (and |H + 1/2| samples); see the module docstring.
CHUNK_W = 1000.0
#: The tolerances the bench reports.
TOLS = (1e-9, 1e-12)
#: r beyond which a lane is stopped as escaped (our kernels' default escape radius).
ESCAPE_RADIUS = 1e5
#: Seconds a worker may take to start and compile before the run is abandoned.
START_TIMEOUT_S = 600.0


def import_heyoka():
    """The heyoka module, or None when it is not installed."""
    try:
        import heyoka
    except ImportError:
        return None
    return heyoka


def not_installed_line() -> str:
    return f"peer heyoka: not installed ({INSTALL_HINT})"


def equations(hy) -> list:
    """The 8 (variable, right-hand side) pairs of one lane: dq/dw = dK/dp, dp/dw = -dK/dq for
    the orbit and for its neighbour, with the constants as ``hy.par[0..6]``."""
    E, L, Q, k0, k1, k2, k3 = (hy.par[i] for i in range(7))

    def rhs(r, th, pr, pt):
        f = 1.0 - 2.0 / r
        g = 1.0 + k0 + k1 / r + k2 / r**2 + k3 / r**3
        s2 = hy.sin(th) ** 2
        u = L - 0.5 * Q * r**2 * s2
        H = -E**2 / (2.0 * f * g) + u**2 / (2.0 * r**2 * s2) + f * pr**2 / (2.0 * g) + pt**2 / (2.0 * r**2)
        K = g * (H + 0.5)
        return [hy.diff(K, pr), hy.diff(K, pt), -hy.diff(K, r), -hy.diff(K, th)]

    v = hy.make_vars("r", "theta", "p_r", "p_theta", "r_n", "theta_n", "p_r_n", "p_theta_n")
    return list(zip(v[:4], rhs(*v[:4]))) + list(zip(v[4:], rhs(*v[4:])))


def make_integrator(hy, tol: float, batch: int, compact_mode: bool = False):
    return hy.taylor_adaptive_batch(equations(hy), np.zeros((8, batch)), pars=np.zeros((7, batch)), tol=tol,
                                    compact_mode=compact_mode)


def run_batch(hy, ta, y, nb, pars, *, d0: float, until: float, chunk_w: float = CHUNK_W,
              pull_back: float | None = None) -> dict:
    """Integrate one batch: orbits ``y`` (B, >=4), neighbours ``nb`` (B, >=4), constants ``pars``
    (B, 7) to w = ``until``; returns per lane "fli", "max_dj", "steps", "ok". ``pull_back``:
    ``indicators.two_particle.PULL_BACK`` (given by the parent to worker processes, which then
    need not import the Taichi side of the package)."""
    if pull_back is None:
        from ..indicators.two_particle import PULL_BACK as pull_back
    B = ta.batch_size
    y, nb, pars = (np.asarray(a, dtype=np.float64) for a in (y, nb, pars))
    ta.set_time(np.zeros(B))
    ta.state[:4] = y[:, :4].T
    ta.state[4:] = nb[:, :4].T
    ta.pars[:] = pars.T
    diff = ta.state[4:] - ta.state[:4]
    d = np.sqrt(np.sum(diff * diff, axis=0))
    acc = np.zeros(B)
    max_dj = np.abs(hamiltonian(y[:, :4], pars) + 0.5)
    steps = np.zeros(B, dtype=np.int64)
    ok = np.ones(B, dtype=bool)
    fli_end = np.full(B, np.nan)
    limit = hy.taylor_outcome.time_limit
    n_chunks = max(1, math.ceil(until / chunk_w - 1e-9))
    for k in range(1, n_chunks + 1):
        t = min(k * chunk_w, until)
        ta.propagate_until(t)
        res = ta.propagate_res
        steps += np.where(ok, np.array([row[3] for row in res], dtype=np.int64), 0)
        failed = np.array([row[0] != limit for row in res])
        if failed.any():  # a non-finite state (e.g. a plunge): no FLI for that lane
            fli_end[failed & ok] = np.nan
            ok &= ~failed
            if not ok.any():
                break
            _park(ta, ~ok, ok, t)
        s = ta.state
        diff = s[4:] - s[:4]
        d = np.where(ok, np.sqrt(np.sum(diff * diff, axis=0)), d0)
        pull = ok & (d >= pull_back)
        if pull.any():
            acc[pull] += np.log10(d[pull] / d0)
            s[4:, pull] = s[:4, pull] + diff[:, pull] * (d0 / d[pull])
            d[pull] = d0
        dj = np.abs(hamiltonian(s[:4].T, ta.pars.T) + 0.5)
        max_dj = np.where(ok, np.fmax(max_dj, dj), max_dj)
        gone = ok & ~((s[0] > 2.0) & (s[0] < ESCAPE_RADIUS) & np.isfinite(d))
        if gone.any():  # captured or escaped: keep the FLI so far
            fli_end[gone] = acc[gone] + np.log10(np.where(np.isfinite(d[gone]), d[gone], d0) / d0)
            ok &= ~gone
            if not ok.any():
                break
            _park(ta, ~ok, ok, t)
    fli = np.where(ok, acc + np.log10(d / d0), fli_end)
    return {"fli": fli, "max_dj": max_dj, "steps": steps, "ok": ok}


def _park(ta, lanes, ok, t: float) -> None:
    """Lanes that are done (failed, captured, escaped) follow a copy of a healthy lane (state and
    constants) from time t on, so that they can neither fail nor stop the batch again."""
    j = int(np.flatnonzero(ok)[0])
    ta.state[:, lanes] = ta.state[:, [j]]
    ta.pars[:, lanes] = ta.pars[:, [j]]
    times = ta.time.copy()
    times[lanes] = t
    ta.set_time(times)


def _worker(tol, batch, compact_mode, cache_dir, d0, until, chunk_w, pull_back, tasks, results, barrier):
    """One process: compile (from the parent's disk cache), wait for the others, then take
    batches from ``tasks`` until the None sentinel."""
    try:
        import heyoka as hy

        if cache_dir:
            hy.llvm_state.set_diskcache_path(cache_dir)
        t0 = time.perf_counter()
        ta = make_integrator(hy, tol, batch, compact_mode)
        results.put(("compiled", os.getpid(), time.perf_counter() - t0))
    except BaseException:
        results.put(("error", os.getpid(), traceback.format_exc()))
        barrier.abort()
        return
    try:
        barrier.wait(START_TIMEOUT_S)
    except threading.BrokenBarrierError:
        return
    try:
        c0 = time.process_time()
        while True:
            item = tasks.get()
            if item is None:
                break
            j, y, nb, pars = item
            results.put(("batch", j, run_batch(hy, ta, y, nb, pars, d0=d0, until=until, chunk_w=chunk_w,
                                                        pull_back=pull_back)))
        results.put(("done", os.getpid(), time.process_time() - c0))
    except BaseException:
        results.put(("error", os.getpid(), traceback.format_exc()))


def _cold_compile(hy, tol: float, batch: int, compact_mode: bool, cache_dir: str) -> float:
    """Build the integrator once in this process with an empty disk cache (``cache_dir``) and no
    in-memory cache: heyoka's cold compile time. Leaves the process's cache path as it was."""
    old = hy.llvm_state.get_diskcache_path()
    try:
        hy.llvm_state.set_diskcache_path(cache_dir)
        hy.llvm_state.clear_memcache()
        t0 = time.perf_counter()
        make_integrator(hy, tol, batch, compact_mode)
        return time.perf_counter() - t0
    finally:
        hy.llvm_state.set_diskcache_path(old)


def _build_with_cache(hy, tol: float, batch: int, compact_mode: bool, cache_dir: str) -> float:
    """Build the integrator once in this process with heyoka's disk cache at ``cache_dir`` (kept)."""
    old = hy.llvm_state.get_diskcache_path()
    try:
        hy.llvm_state.set_diskcache_path(cache_dir)
        t0 = time.perf_counter()
        make_integrator(hy, tol, batch, compact_mode)
        return time.perf_counter() - t0
    finally:
        hy.llvm_state.set_diskcache_path(old)


def two_particle_fli(state, neighbour, params, *, d0: float, until: float, tol: float, processes: int = 1,
                     chunk_w: float = CHUNK_W, compact_mode: bool = False, batch: int | None = None,
                     cache_dir: str | None = None) -> dict:
    """heyoka's two-particle FLI at w = ``until`` of the orbits ``state`` (N, >=4) with
    neighbours ``neighbour`` (N, >=4) and constants ``params`` (N, 7), on ``processes`` processes.

    Returns {"fli", "max_dj", "steps", "ok"} (arrays (N,)) and "wall_s" (from the moment every
    process has compiled to the last result), "compile_cold_s" (one build, empty caches),
    "compile_warm_s" (the slowest process's build from the disk cache), "cpu_s", "batch_size",
    "processes", "tol", "chunk_w", "compact_mode", "heyoka" (version).

    ``cache_dir``: heyoka's disk cache to use and keep (a fresh process then builds from it when
    an earlier one filled it); default a private one, emptied, so that compile_cold_s is a cold build."""
    from ..indicators.two_particle import PULL_BACK

    hy = import_heyoka()
    if hy is None:
        raise RuntimeError(not_installed_line())
    state, neighbour = np.atleast_2d(state), np.atleast_2d(neighbour)
    params = np.broadcast_to(np.asarray(params, dtype=np.float64), (state.shape[0], 7))
    n = state.shape[0]
    B = int(batch or hy.recommended_simd_size())
    processes = max(1, min(int(processes), -(-n // B)))
    pad = np.r_[np.arange(n), np.full(-n % B, n - 1)]  # the last batch is filled with the last point
    with tempfile.TemporaryDirectory(prefix="nonschw-heyoka-") as private:
        if cache_dir is None:
            cache_dir = private
            cold = _cold_compile(hy, tol, B, compact_mode, cache_dir)
        else:  # the parent's build from (or into) the given cache
            cold = _build_with_cache(hy, tol, B, compact_mode, cache_dir)
        ctx = multiprocessing.get_context("spawn")
        tasks, results, barrier = ctx.Queue(), ctx.Queue(), ctx.Barrier(processes + 1)
        for j in range(len(pad) // B):
            idx = pad[j * B:(j + 1) * B]
            tasks.put((j, state[idx, :4], neighbour[idx, :4], params[idx]))
        for _ in range(processes):
            tasks.put(None)
        procs = [ctx.Process(target=_worker, daemon=True,
                             args=(tol, B, compact_mode, cache_dir, d0, until, chunk_w, PULL_BACK, tasks, results,
                                   barrier))
                 for _ in range(processes)]
        for p in procs:
            p.start()
        try:
            try:
                barrier.wait(START_TIMEOUT_S)
            except threading.BrokenBarrierError:
                pass
            t0 = time.perf_counter()
            out = {"fli": np.full(len(pad), np.nan), "max_dj": np.full(len(pad), np.nan),
                   "steps": np.zeros(len(pad), np.int64), "ok": np.zeros(len(pad), bool)}
            warm, cpu, done = [], 0.0, 0
            while done < processes:
                try:
                    msg = results.get(timeout=5.0)
                except _queue.Empty:
                    if not any(p.is_alive() for p in procs):
                        raise RuntimeError("heyoka workers died without a result") from None
                    continue
                if msg[0] == "error":
                    barrier.abort()
                    raise RuntimeError(f"heyoka worker failed:\n{msg[2]}")
                if msg[0] == "compiled":
                    warm.append(msg[2])
                elif msg[0] == "batch":
                    j = msg[1]
                    for key in out:
                        out[key][j * B:(j + 1) * B] = msg[2][key]
                elif msg[0] == "done":
                    cpu += msg[2]
                    done += 1
            wall = time.perf_counter() - t0
        finally:
            for p in procs:
                p.join(timeout=10)
                if p.is_alive():
                    p.terminate()
    return {**{k: v[:n] for k, v in out.items()}, "wall_s": wall, "compile_cold_s": cold,
            "compile_warm_s": max(warm) if warm else float("nan"), "cpu_s": cpu, "batch_size": B,
            "processes": processes, "tol": tol, "chunk_w": chunk_w, "compact_mode": compact_mode,
            "heyoka": hy.__version__}


def fig06a_points(spec):
    """(state (N, 5), neighbour (N, 5), params (N, 7), ok (N,)) of a fig06a-like FLI spec: our
    initial states and two-particle neighbours (the same points our scan integrates)."""
    from ..indicators.two_particle import neighbour_states
    from ..systems.deformed_schwarzschild import initial_states

    params, r0, pr0, _, _ = spec.orbit_table()
    state, status = initial_states(params, r0, pr0=pr0)
    nb, ok = neighbour_states(state, params, spec.d0)
    return state, nb, params, (status == Status.OK) & ok


def main(argv=None) -> None:
    """``python -m nonschw_ti.bench.heyoka [--tol T] [--cache DIR]``: the fig06a quick points (all
    of them, one process per core) as one fresh process would run them; one JSON line: the FLIs
    (null where the start is forbidden), "wall_s" (the integration), "compile_s" (the parent's
    build), "processes", "batch_size", "heyoka"."""
    import argparse
    import json

    from ..scan import find_spec, load_spec

    parser = argparse.ArgumentParser(prog="python -m nonschw_ti.bench.heyoka")
    parser.add_argument("--tol", type=float, default=TOLS[-1])
    parser.add_argument("--cache", default=None, help="heyoka disk cache folder (kept; default a private one)")
    args = parser.parse_args(argv)
    spec = load_spec(find_spec("fig06a"), "quick")
    state, nb, params, ok = fig06a_points(spec)
    r = two_particle_fli(state[ok], nb[ok], params[ok], d0=spec.d0, until=spec.until, tol=args.tol,
                         processes=len(os.sched_getaffinity(0)), cache_dir=args.cache)
    fli = np.full(spec.n_orbits, np.nan)
    fli[ok] = r["fli"]
    print(json.dumps({"fli": [float(v) if np.isfinite(v) else None for v in fli], "wall_s": r["wall_s"],
                      "compile_s": r["compile_cold_s"], "processes": r["processes"], "batch_size": r["batch_size"],
                      "heyoka": r["heyoka"]}))


if __name__ == "__main__":
    main()
