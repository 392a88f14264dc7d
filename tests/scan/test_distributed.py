"""Scans on a Dask cluster: identical to a local run, survive a killed worker, resume."""
import os
import signal
import threading
import time

import pytest

distributed = pytest.importorskip("distributed")  # part of the test extra; skip only without it

from nonschw_ti.scan import journal as storage  # noqa: E402
from nonschw_ti.scan import read_dataset  # noqa: E402
from nonschw_ti.scan import run_scan  # noqa: E402
from nonschw_ti.scan import parse_spec  # noqa: E402

from conftest import fig6a_spec  # noqa: E402

TILE = 3  # orbits per tile: 8 tiles of the 24-orbit spec


@pytest.fixture(scope="module")
def cluster():
    c = distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None,
                                 silence_logs=50)
    yield c
    c.close()


@pytest.fixture(scope="module")
def local_run(tmp_path_factory):
    spec = parse_spec(fig6a_spec(4e5))
    out = run_scan(spec, tmp_path_factory.mktemp("local"), tile_size=TILE, show_progress=False)
    return read_dataset(out.mcap)


def _worker_pids(address):
    with distributed.Client(address) as client:
        return client.run(os.getpid)


def test_dask_run_is_bit_identical_to_a_local_run(cluster, local_run, tmp_path):
    spec = parse_spec(fig6a_spec(4e5))
    out = run_scan(spec, tmp_path, tile_size=TILE, show_progress=False, scheduler=cluster.scheduler_address)
    assert out.complete and out.tiles_run == 8
    ds = read_dataset(out.mcap)
    assert ds.digest == local_run.digest
    workers = {w for w in (storage.message_arrays(m)["worker"] for t, m, _ in storage.read_journal(out.mcap).messages
                           if t == "/scan/timing")}
    assert len(workers) == 2, workers  # both workers computed tiles; only this process wrote the file


def test_an_extend_on_dask_is_bit_identical_to_the_direct_local_run(cluster, local_run, tmp_path):
    from nonschw_ti.scan.extend import extend_scan

    short = run_scan(parse_spec(fig6a_spec(2e5)), tmp_path / "short", tile_size=TILE, show_progress=False)
    out = extend_scan(short.mcap, tmp_path / "extended", until=4e5, tile_size=TILE, show_progress=False,
                      scheduler=cluster.scheduler_address)
    assert out.complete and out.tiles_run == 8
    assert read_dataset(out.mcap).digest == local_run.digest  # (the seeds went with the tasks)


@pytest.mark.slow
def test_killed_worker_is_retried_and_the_scan_completes_identically(cluster, local_run, tmp_path):
    spec = parse_spec(fig6a_spec(4e5))
    path = tmp_path / "resume_test.mcap"
    pids = list(_worker_pids(cluster.scheduler_address).values())
    killed = {}

    def killer():
        t0 = time.time()
        while time.time() - t0 < 600:  # a hang guard, not a speed limit
            try:
                n = sum(1 for t, _, _ in storage.read_journal(path).messages if t == "/scan/tile")
            except Exception:
                n = 0
            if n >= 1:
                os.kill(pids[0], signal.SIGKILL)
                killed["at"] = n
                return
            time.sleep(0.02)

    th = threading.Thread(target=killer)
    th.start()
    out = run_scan(spec, tmp_path, tile_size=TILE, show_progress=False, scheduler=cluster.scheduler_address)
    th.join()
    assert killed and killed["at"] < 8, killed
    assert out.complete and out.tiles_run == 8
    assert read_dataset(path).digest == local_run.digest
    # the nanny has replaced the killed worker
    deadline = time.time() + 300  # a hang guard, not a speed limit
    while len(_worker_pids(cluster.scheduler_address)) < 2 and time.time() < deadline:
        time.sleep(0.5)
    assert pids[0] not in _worker_pids(cluster.scheduler_address).values()


def _cut_inside_the_tiles(data: bytes, path) -> None:
    """``path``: a prefix of the journal ``data`` that holds some of its 8 tiles, not all (the cut
    is searched for: where the tiles end in the file depends on the size of its summary)."""
    for share in [k / 40 for k in range(1, 40)]:
        path.write_bytes(data[: int(len(data) * share)])
        n = sum(1 for t, _, _ in storage.read_journal(path).messages if t == "/scan/tile")
        if 2 <= n <= 6:
            return
    raise AssertionError("no cut of the journal holds 2 to 6 of its tiles")


def test_resume_on_dask_from_a_cut_journal(cluster, local_run, tmp_path):
    path = tmp_path / "resume_test.mcap"
    _cut_inside_the_tiles(local_run.path.read_bytes(), path)
    spec = parse_spec(fig6a_spec(4e5))
    out = run_scan(spec, tmp_path, resume=True, show_progress=False, scheduler=cluster.scheduler_address)
    assert 0 < out.tiles_recovered < 8 and out.tiles_recovered + out.tiles_run == 8
    assert read_dataset(path).digest == local_run.digest


def test_cli_workers_and_bad_scheduler(tmp_path):
    import json
    import subprocess
    import sys

    spec = tmp_path / "resume_test.toml"
    spec.write_text(fig6a_spec(4e5))
    env = dict(os.environ, TI_SKIP_VERSION_CHECK="ON")
    out = subprocess.run([sys.executable, "-m", "nonschw_ti", "scan", str(spec), "--preset", "quick", "--out",
                          str(tmp_path / "o"), "--workers", "2", "--json", "--no-plots"],
                         capture_output=True, text=True, env=env, timeout=300)
    assert out.returncode == 0, out.stderr
    assert json.loads(out.stdout)["complete"]
    bad = subprocess.run([sys.executable, "-m", "nonschw_ti", "scan", str(spec), "--out", str(tmp_path / "b"),
                          "--scheduler", "tcp://127.0.0.1:9"], capture_output=True, text=True, env=env, timeout=300)
    assert bad.returncode == 2 and "cannot reach the Dask scheduler" in bad.stderr
    junk = subprocess.run([sys.executable, "-m", "nonschw_ti", "scan", str(spec), "--out", str(tmp_path / "j"),
                           "--scheduler", "not-a-url"], capture_output=True, text=True, env=env, timeout=300)
    assert junk.returncode == 2 and len(junk.stderr.strip().splitlines()) == 1 and "not-a-url" in junk.stderr
    both = subprocess.run([sys.executable, "-m", "nonschw_ti", "scan", str(spec), "--out", str(tmp_path / "c"),
                           "--scheduler", "tcp://127.0.0.1:9", "--workers", "2"], capture_output=True, text=True,
                          env=env, timeout=300)
    assert both.returncode == 2 and "not both" in both.stderr


def test_a_refined_map_on_dask_is_bit_identical_to_a_local_run(cluster, tmp_path):
    """Each level's tiles go out as tasks once the level before is back; one client for all levels."""
    from test_refine import TILE as REFINE_TILE, map_spec

    spec = parse_spec(map_spec())
    here = run_scan(spec, tmp_path / "local", tile_size=REFINE_TILE, show_progress=False)
    there = run_scan(spec, tmp_path / "dask", tile_size=REFINE_TILE, show_progress=False,
                     scheduler=cluster.scheduler_address)
    assert there.complete and there.tiles_run == here.tiles_run and here.levels == 2
    assert read_dataset(there.mcap).digest == read_dataset(here.mcap).digest


def test_the_local_cluster_takes_no_client_without_its_credentials():
    """--workers N starts a scheduler on 127.0.0.1 with TLS and throwaway certificates: a local
    process without them (plain TCP, or TLS without the key) cannot join and run code, and the
    scheduler's and workers' HTTP listeners (no credentials there) serve no page."""
    import urllib.error
    import urllib.request

    from distributed.security import Security

    from nonschw_ti.scan.distributed import dask_client

    with dask_client(None, 1) as client:
        address = client.scheduler.address
        assert address.startswith("tls://127.0.0.1:"), address
        assert client.submit(lambda: 41 + 1).result() == 42  # the run's own client works
        for other, security in ((address.replace("tls://", "tcp://"), None), (address, Security.temporary())):
            with pytest.raises((OSError, TimeoutError)):  # plain TCP; TLS with a certificate of its own
                intruder = distributed.Client(other, security=security, timeout="3s")
                intruder.run(os.getpid)  # (not reached: code would run on the workers as the user)
        ports = [client.scheduler_info()["services"]["dashboard"]]
        ports += [port for port in client.run(lambda dask_worker: dask_worker.http_server.port).values()]
        assert len(ports) == 2
        for port in ports:  # status pages, metrics, the proxy to the workers: none served
            for page in ("/health", "/metrics", "/info/main/workers.html", "/json/identity.json", "/proxy/1/x/y"):
                with pytest.raises(urllib.error.HTTPError) as answer:
                    urllib.request.urlopen(f"http://127.0.0.1:{port}{page}", timeout=10)
                assert answer.value.code == 404, (port, page)
