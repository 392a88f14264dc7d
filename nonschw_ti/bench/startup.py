"""``bench --startup``: what a command costs as users meet it, in fresh processes.

Each case is a ``nonschw-ti`` command run as a new process (``python -m nonschw_ti ... --json``)
twice: with an empty Taichi offline cache (cold: Taichi's front end and LLVM) and again with the
cache the first run left (warm: the front end and loading the cached code). From outside: the
wall time; from the command's JSON: ``build_s`` (building and loading its kernels) and the work
itself (``kernel_s`` of a scan, ``wall_s`` of orbit/fli: the stepping). The fixed cost is
wall - work: starting Python, imports, building kernels and writing the outputs (figures, the
recording). Each scan writes into a fresh folder, so that no run reuses an earlier journal.

Python's bytecode of this package is compiled once before the cases, as ``pip install`` does
(``installed_env``): the costs are those of an installed package, also where the environment
sets PYTHONDONTWRITEBYTECODE.

The peer: the fig06a quick points with heyoka (``bench.heyoka``, tol 1e-12, one process per
core) as fresh processes too, cold (empty heyoka disk cache) and warm, against our fig06a quick
at alpha = 3/2 (sigma = 0.04 to tau = 2e6) as a fresh ``nonschw-ti scan``; the readings
(FLI >= threshold) are compared at every point.
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from ..errors import NonschwError, install_hint

#: (label, the command's arguments) of the cases; "{alpha_spec}" is the fig06a alpha = 3/2 spec file.
CASES = (
    ("scan fig06a --preset quick", ["scan", "fig06a", "--preset", "quick"]),
    ("scan fig02 --preset quick", ["scan", "fig02", "--preset", "quick"]),
    ("scan map_Q_k0 --preset tiny", ["scan", "map_Q_k0", "--preset", "tiny"]),
    ("scan fig06a quick, alpha = 3/2", ["scan", "{alpha_spec}", "--preset", "quick"]),
    ("orbit", ["orbit"]),
    ("fli", ["fli"]),
)
#: The issue's targets (seconds): the fixed cost (wall - work) of every case, warm and cold.
WARM_FIXED_TARGET = 1.5
COLD_FIXED_TARGET = 10.0
#: ours (fig06a quick, alpha = 3/2, fresh scan) / heyoka (tol 1e-12, fresh processes), wall.
PEER_RATIO_TARGET = 0.5
PEER_TOL = 1e-12
#: |FLI - threshold| beyond which two readings must agree.
FAR = 1.0
TIMEOUT_S = 900


def _run(argv: list[str], env: dict) -> tuple[float, dict]:
    """(wall seconds, the JSON it printed) of one fresh process."""
    t0 = time.perf_counter()
    out = subprocess.run(argv, env=env, capture_output=True, text=True, timeout=TIMEOUT_S, stdin=subprocess.DEVNULL)
    wall = time.perf_counter() - t0
    if out.returncode != 0:  # (one line: the process's last line on stderr)
        last = (out.stderr.strip().splitlines() or [""])[-1][-400:]
        raise NonschwError(f"{' '.join(argv[2:])} failed ({out.returncode}): {last}")
    return wall, json.loads(out.stdout.strip().splitlines()[-1])


def installed_env(pycache: Path) -> dict:
    """The environment of a fresh command as installed: this package's bytecode compiled once
    into ``pycache`` (as ``pip install`` compiles it), even where PYTHONDONTWRITEBYTECODE is set
    (which would have every process compile the package's modules from source again)."""
    env = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}
    env["PYTHONPYCACHEPREFIX"] = str(pycache)
    subprocess.run([sys.executable, "-m", "compileall", "-q", str(Path(__file__).parents[1])], env=env,
                   stdout=subprocess.DEVNULL, check=True, timeout=TIMEOUT_S)
    return env


def _case_row(label: str, args: list[str], cache: str, scratch: Path, phase: str, env: dict) -> dict:
    env = dict(env, TI_OFFLINE_CACHE_FILE_PATH=cache, TI_SKIP_VERSION_CHECK="ON")
    argv = [sys.executable, "-m", "nonschw_ti", *args, "--json"]
    if args[0] == "scan":
        argv += ["--out", str(scratch / f"{len(list(scratch.iterdir()))}-{phase}")]
    wall, out = _run(argv, env)
    work = float(out["kernel_s"] if args[0] == "scan" else out["wall_s"])
    return {"case": label, "cache": phase, "wall_s": wall, "build_s": float(out.get("build_s", float("nan"))),
            "work_s": work, "fixed_s": wall - work, "mcap": out.get("mcap")}


def startup_table(cases=CASES, env: dict | None = None) -> list[dict]:
    """Every case cold then warm (module doc), each in its own fresh offline cache; ``env``: the
    processes' environment (default ``installed_env`` in a temporary folder)."""
    from .peer import fig06a_alpha_text

    rows = []
    with tempfile.TemporaryDirectory(prefix="nonschw-startup-") as tmp:
        root = Path(tmp)
        alpha_spec = root / "fig06a_alpha.toml"
        alpha_spec.write_text(fig06a_alpha_text())
        scratch = root / "out"
        scratch.mkdir()
        env = installed_env(root / "pycache") if env is None else env
        for label, args in cases:
            args = [str(alpha_spec) if a == "{alpha_spec}" else a for a in args]
            cache = tempfile.mkdtemp(prefix="ticache-", dir=tmp)
            for phase in ("cold", "warm"):
                row = _case_row(label, args, cache, scratch, phase, env)
                if row["mcap"]:
                    row["fli"] = _scan_fli(row.pop("mcap"))
                rows.append(row)
    return rows


def _scan_fli(mcap: str) -> list:
    from ..scan.dataset import read_dataset

    ds = read_dataset(mcap)
    return [None if not np.isfinite(v) else float(v) for v in np.asarray(ds.fli, dtype=np.float64)]


def heyoka_fresh(tol: float = PEER_TOL, env: dict | None = None) -> list[dict] | None:
    """heyoka on the fig06a quick points as fresh processes, cold then warm (a heyoka disk cache
    of its own; ``env``: the processes' environment, default this one); None when heyoka is not
    installed."""
    from . import heyoka as ph

    if ph.import_heyoka() is None:
        return None
    rows = []
    with tempfile.TemporaryDirectory(prefix="nonschw-heyoka-cache-") as cache:
        for phase in ("cold", "warm"):
            argv = [sys.executable, "-m", "nonschw_ti.bench.heyoka", "--tol", repr(tol), "--cache", cache]
            wall, out = _run(argv, dict(os.environ if env is None else env))
            rows.append({"cache": phase, "wall_s": wall, "tol": tol, "work_s": out["wall_s"],
                         "compile_s": out["compile_s"], "processes": out["processes"],
                         "batch_size": out["batch_size"], "fli": out["fli"], "heyoka": out["heyoka"]})
    return rows


def _readings_differ(ours, theirs, threshold: float) -> tuple[int, int]:
    """(points whose readings differ, those of them with both FLIs more than FAR from the threshold)."""
    a = np.array([np.nan if v is None else v for v in ours], dtype=np.float64)
    b = np.array([np.nan if v is None else v for v in theirs], dtype=np.float64)
    differ = (a >= threshold) != (b >= threshold)
    far = (np.abs(a - threshold) > FAR) & (np.abs(b - threshold) > FAR)
    return int(differ.sum()), int((differ & far).sum())


def scratch_folder() -> str:
    """The temporary folder the fresh processes' bytecode, kernel caches and journals go to,
    checked first: TMPDIR, which the processes inherit (Python's tempfile would pass over a bad
    one silently, and the processes then fail), must be a writable folder with room (1 MiB is
    written there and removed)."""
    given = os.environ.get("TMPDIR")
    where = given or tempfile.gettempdir()
    name = f"TMPDIR={given}" if given else f"the temporary folder {where} (TMPDIR is not set)"
    if not os.path.isdir(where):
        raise NonschwError(f"{name} is not a folder; bench --startup writes its caches there (set TMPDIR to a "
                           "writable folder)")
    try:
        with tempfile.TemporaryFile(dir=where) as probe:
            probe.write(b"\0" * (1 << 20))
            probe.flush()
            os.fsync(probe.fileno())
    except OSError as exc:
        raise NonschwError(f"{name} cannot be written ({exc.strerror or type(exc).__name__}); bench --startup "
                           "writes its caches there (set TMPDIR to a writable folder with room)") from None
    return where


def run_startup(peer: bool = True) -> dict:
    where = scratch_folder()
    try:
        with tempfile.TemporaryDirectory(prefix="nonschw-startup-pycache-", dir=where) as pycache:
            env = installed_env(Path(pycache))
            rows = startup_table(env=env)
            hy = heyoka_fresh(env=env) if peer else None
    except OSError as exc:
        if exc.errno is None:
            raise
        raise NonschwError(f"{exc.filename or where}: {exc.strerror} (TMPDIR={where}, where bench --startup "
                           "writes its caches)") from None
    except subprocess.CalledProcessError as exc:
        raise NonschwError(f"{' '.join(map(str, exc.cmd[1:]))} failed ({exc.returncode}) with TMPDIR={where}") from None
    result = {"cases": rows, "targets": []}
    for row in rows:
        limit = WARM_FIXED_TARGET if row["cache"] == "warm" else COLD_FIXED_TARGET
        result["targets"].append({"target": f"{row['case']}, {row['cache']} cache: fixed cost <= {limit:g} s",
                                  "value": row["fixed_s"], "met": bool(row["fixed_s"] <= limit)})
    result["heyoka"] = hy
    if hy:
        ours = {r["cache"]: r for r in rows if r["case"].endswith("alpha = 3/2")}
        for phase in ("cold", "warm"):
            theirs = next(r for r in hy if r["cache"] == phase)
            ratio = ours[phase]["wall_s"] / theirs["wall_s"]
            n_diff, n_far = _readings_differ(ours[phase]["fli"], theirs["fli"], 6.0)
            result["targets"].append({
                "target": f"fig06a quick alpha = 3/2 fresh scan / heyoka tol {PEER_TOL:g} fresh, {phase}: "
                          f"<= {PEER_RATIO_TARGET:g}x, no differing reading more than {FAR:g} from the threshold",
                "value": ratio, "differ": n_diff, "differ_far": n_far,
                "met": bool(ratio <= PEER_RATIO_TARGET and n_far == 0)})
    return result


def format_startup(result: dict) -> str:
    lines = ["fresh processes (python -m nonschw_ti ... --json, bytecode compiled as pip install does): wall from "
             "outside; build = building and loading kernels; work = the stepping; fixed = wall - work",
             f"{'case':34} {'cache':5} {'wall s':>7} {'build s':>7} {'work s':>7} {'fixed s':>7}"]
    for r in result["cases"]:
        lines.append(f"{r['case']:34} {r['cache']:5} {r['wall_s']:7.2f} {r['build_s']:7.2f} {r['work_s']:7.2f} "
                     f"{r['fixed_s']:7.2f}")
    for r in result.get("heyoka") or ():
        lines.append(f"{'heyoka ' + r['heyoka'] + ' fig06a quick tol ' + format(r['tol'], 'g'):34} {r['cache']:5} "
                     f"{r['wall_s']:7.2f} {r['compile_s']:7.2f} {r['work_s']:7.2f} {r['wall_s'] - r['work_s']:7.2f}")
    if result.get("heyoka") is None:
        lines.append(f"heyoka: not installed ({install_hint('peer')}); no peer rows")
    lines += ["", "targets:"]
    for t in result["targets"]:
        extra = f" (differing readings {t['differ']}, far from 6: {t['differ_far']})" if "differ" in t else ""
        lines.append(f"  {'met' if t['met'] else 'NOT met':7} {t['target']}: {t['value']:.2f}{extra}")
    return "\n".join(lines)
