"""Running a scan's tiles as tasks on a Dask cluster; only the client writes the journal.

Workers initialise Taichi lazily inside the task thread (Taichi kernels must run in the thread
that called ``ti.init``), so clusters should run one thread per worker process
(``threads_per_worker=1``); the Taichi CPU thread count inside a task is the scan's ``threads``
(default 1 per worker). A task returns plain numpy arrays. A worker that dies mid-task is
replaced by its nanny and the scheduler runs the task again elsewhere; a tile computed twice
gives the same arrays (each orbit is independent and deterministic), and the client writes each
tile once, so results are identical to a local run.
"""
from __future__ import annotations

import contextlib
import os
import secrets
import socket

from ..errors import NonschwError, install_hint
from .tile import compute_tile


def tile_task(spec, orbits, arch: str, threads: int, lanes: int | None = None, seeds: dict | None = None) -> dict:
    """The Dask task: ``tile.compute_tile`` in the worker (``seeds``: the end states its orbits go
    on from, ``nonschw-ti extend``), plus who computed it."""
    out = compute_tile(spec, orbits, arch=arch, threads=threads, lanes=lanes, seeds=seeds)
    out["worker"] = f"{socket.gethostname()}:{os.getpid()}"
    return out


def local_security():
    """TLS with throwaway certificates for a local cluster (``Security.temporary``): only this
    process holds the key, so no other local process (or user) can join the scheduler and run
    code on its workers."""
    from distributed.security import Security

    try:
        return Security.temporary()
    except ImportError:  # Security.temporary needs the cryptography package
        raise NonschwError(f"a local Dask cluster needs TLS certificates, from the cryptography package: "
                           f"{install_hint('dask')}") from None


@contextlib.contextmanager
def dask_client(scheduler: str | None = None, workers: int | None = None):
    """A ``distributed.Client``: connected to ``scheduler`` (tcp://HOST:PORT), or to a local
    cluster of ``workers`` single-threaded worker processes started (and stopped) here, on
    127.0.0.1 with TLS and temporary credentials (``local_security``)."""
    try:
        from distributed import Client, LocalCluster
    except ImportError:
        raise NonschwError(f"Dask is not installed: {install_hint('dask')}") from None
    if scheduler:
        try:
            client = Client(scheduler, timeout="20s")
        except ValueError as exc:  # (distributed's words for an address it cannot parse)
            raise NonschwError(f"--scheduler {scheduler!r} is not a scheduler address like tcp://HOST:PORT "
                               f"({str(exc).splitlines()[0]})") from None
        except (OSError, TimeoutError) as exc:
            raise NonschwError(f"cannot reach the Dask scheduler {scheduler!r} ({type(exc).__name__})") from None
        try:
            yield client
        finally:
            client.close()
        return
    if not workers or workers < 1:
        raise NonschwError(f"--workers {workers!r} must be >= 1")
    from ..resources import cores

    if workers > cores():
        raise NonschwError(f"--workers {workers}: a local cluster here has at most {cores()} workers, one per core "
                           f"({cores()} cores); for more, start a cluster and give --scheduler")
    import dask

    security = local_security()
    # The scheduler and each worker also listen for plain HTTP (status pages, metrics, a proxy to
    # the workers), on 127.0.0.1 without credentials; with no routes they answer nothing but 404.
    # (The nannies hand this config to the worker processes they start.)
    with dask.config.set({"distributed.scheduler.http.routes": [], "distributed.worker.http.routes": []}):
        cluster = LocalCluster(n_workers=int(workers), threads_per_worker=1, processes=True, host="127.0.0.1",
                               protocol="tls", security=security, dashboard_address=None, silence_logs=40)
        client = Client(cluster, security=security)
        try:
            yield client
        finally:
            client.close()
            cluster.close()


def run_tiles(client, spec, tiles: list, *, arch: str, threads: int, stop, lanes: int | None = None,
              scattered=None):
    """Submit every tile ([(tile, its orbits)] or [(tile, its orbits, its seeds)]); yield (tile, result) as they complete. ``stop()``
    true: cancel the rest. ``scattered``: the spec already scattered to the workers (a run that
    submits several batches keeps one, so that no batch's end releases the next one's spec)."""
    from distributed import as_completed  # optional dependency (the dask extra)

    # Keys of this run's own (the spec's digest, then a token): a run of the same spec just before,
    # whose keys the scheduler may not have forgotten yet, shares none of them.
    run = f"{spec.digest()[:12]}-{secrets.token_hex(4)}"
    scattered = client.scatter(spec, broadcast=True, hash=False) if scattered is None else scattered
    futures = {}
    for t, orbits, *seeds in tiles:
        fut = client.submit(tile_task, scattered, orbits, arch, threads, lanes, *seeds,
                            key=f"nonschw-{run}-tile-{t}", pure=False, retries=3)
        futures[fut] = t
    done = as_completed(list(futures))
    try:
        for fut in done:
            if stop():
                break
            yield futures[fut], fut.result()
    finally:
        for fut in futures:
            if not fut.done():
                fut.cancel()
