"""Compile time: each kernel variant compiled in a fresh process, with an empty Taichi offline
cache (cold), then again in another fresh process with the same cache folder (warm); the cache
each wrote, and whether the warm process wrote to it again (``bench --compile``; part of the
full bench).
"""
from __future__ import annotations

import json
import os
import pathlib
import subprocess
import sys
import tempfile
import time

from ..api import propagate
from ..engine import runtime
from .rates import SIGMA, fig6a_batch


#: (name, propagate options) of the variants whose compile time is reported
COMPILE_VARIANTS = (("literal", {}), ("fused", {"fused": True}), ("fli-two-particle", {"indicator": "two-particle"}),
                    ("fli-tangent", {"indicator": "tangent"}), ("section", {"section": True}))
#: Taichi reads its offline cache folder from this variable (runtime.ensure passes no path)
CACHE_ENV = "TI_OFFLINE_CACHE_FILE_PATH"


def compile_probe(name: str) -> dict:
    """In this (fresh) process: ti.init, then the first 10-step launch of variant ``name`` (its
    compile, or its load from the offline cache) and a second one (the launch alone)."""
    from ..indicators import Section

    opts = dict(dict(COMPILE_VARIANTS)[name])
    if opts.pop("section", False):
        opts["section"] = Section(capacity=64)
    t0 = time.perf_counter()
    runtime.ensure("cpu", 1)
    t1 = time.perf_counter()
    state, params, status = fig6a_batch(2)
    propagate(state, params, SIGMA, 10, status=status, **opts)
    t2 = time.perf_counter()
    propagate(state, params, SIGMA, 10, status=status, **opts)
    t3 = time.perf_counter()
    return {"variant": name, "init_s": t1 - t0, "first_call_s": t2 - t1, "second_call_s": t3 - t2,
            "compile_s": max(0.0, (t2 - t1) - (t3 - t2))}


def _probe_main(name: str) -> None:
    print(json.dumps(compile_probe(name)))


def cache_snapshot(folder) -> dict:
    """{relative path: (size, mtime_ns)} of every file under ``folder``."""
    root = pathlib.Path(folder)
    return {str(p.relative_to(root)): (p.stat().st_size, p.stat().st_mtime_ns)
            for p in sorted(root.rglob("*")) if p.is_file()}


def run_compile_probe(name: str, cache_dir, timeout: float = 600) -> dict:
    """``compile_probe(name)`` in a fresh Python process whose Taichi offline cache is ``cache_dir``."""
    env = dict(os.environ, **{CACHE_ENV: str(cache_dir)})
    code = "import sys; from nonschw_ti.bench.compile import _probe_main; _probe_main(sys.argv[1])"
    t0 = time.perf_counter()
    out = subprocess.run([sys.executable, "-c", code, name], env=env, capture_output=True, text=True, timeout=timeout)
    if out.returncode != 0:
        raise RuntimeError(f"compile probe {name} failed: {out.stderr.strip()[-300:]}")
    res = json.loads(out.stdout.strip().splitlines()[-1])
    res["process_s"] = time.perf_counter() - t0
    return res


def compile_table(variants=None) -> list[dict]:
    """Per variant: cold compile (empty offline cache), warm (same cache, fresh process), the
    cache it wrote and whether the warm process wrote to it again (``recompiled_warm``)."""
    rows = []
    for name in variants or [v for v, _ in COMPILE_VARIANTS]:
        with tempfile.TemporaryDirectory(prefix="nonschw-ticache-") as tmp:
            cold = run_compile_probe(name, tmp)
            after_cold = cache_snapshot(tmp)
            warm = run_compile_probe(name, tmp)
            after_warm = cache_snapshot(tmp)
        rows.append({"variant": name, "cold_s": cold["compile_s"], "warm_s": warm["compile_s"],
                     "init_s": cold["init_s"], "launch_s": warm["second_call_s"],
                     "cold_process_s": cold["process_s"], "warm_process_s": warm["process_s"],
                     "cache_files": len(after_cold), "cache_bytes": int(sum(s for s, _ in after_cold.values())),
                     "recompiled_warm": after_warm != after_cold})
    return rows


def format_compile(rows: list[dict]) -> list[str]:
    lines = ["compile time per kernel variant (fresh process; cold: empty Taichi offline cache, warm: the same "
             "cache again)", f"{'variant':16} {'cold s':>7} {'warm s':>7} {'init s':>7} {'cache':>9} {'rewritten':>9}"]
    for r in rows:
        lines.append(f"{r['variant']:16} {r['cold_s']:7.2f} {r['warm_s']:7.2f} {r['init_s']:7.2f} "
                     f"{r['cache_bytes'] / 1e3:7.0f}kB {'yes' if r['recompiled_warm'] else 'no':>9}")
    return lines
