"""Lazy, explicit Taichi initialisation (never at import).

``ensure(arch, threads)`` initialises Taichi once in the calling thread with float64,
``fast_math=False`` and a fixed CPU thread count; asking again for the same (arch, threads)
is free, asking for different ones resets Taichi (compiled kernels are rebuilt lazily).
Taichi's banners on stdout are discarded (``nonschw_ti._taichi``) so that ``--json`` output stays clean.
"""
from __future__ import annotations

import os
import threading

from .._taichi import quiet_stdout, ti
from ..errors import NonschwError

ARCHES = ("cpu", "cuda")
_current: dict = {"arch": None, "threads": None, "thread": None}
_reset_hooks: list = []


def default_threads() -> int:
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not Linux
        return max(1, os.cpu_count() or 1)


def ensure(arch: str = "cpu", threads: int | None = None) -> dict:
    """Initialise Taichi for ``arch`` ('cpu' or 'cuda') with ``threads`` CPU threads.

    Returns a description {"arch", "threads"}. Raises ``NonschwError`` for an unknown arch or
    one that this machine does not have (Taichi would silently fall back to the CPU).
    """
    if arch not in ARCHES:
        raise NonschwError(f"unknown arch {arch!r}; allowed: {', '.join(ARCHES)}")
    threads = default_threads() if threads is None else int(threads)
    if threads < 1:
        raise NonschwError(f"threads = {threads} must be >= 1")
    if (_current["arch"], _current["threads"], _current["thread"]) == (arch, threads, threading.get_ident()):
        return describe()
    ti.set_logging_level(ti.ERROR)  # e.g. "libcuda.so not found" is reported by us, in one line
    if _current["arch"] is not None:
        with quiet_stdout():
            ti.reset()
        for hook in _reset_hooks:
            hook()
    try:
        with quiet_stdout():
            ti.init(arch=getattr(ti, arch), default_fp=ti.f64, default_ip=ti.i32, fast_math=False,
                    cpu_max_num_threads=threads, log_level=ti.ERROR, enable_fallback=False)
        got = ti.lang.impl.current_cfg().arch
    except Exception:  # Taichi raises various types when a backend is missing
        got = None
    if got != getattr(ti, arch):
        _current.update(arch=None, threads=None, thread=None)
        raise NonschwError(f"arch {arch!r} is not available on this machine")
    _current.update(arch=arch, threads=threads, thread=threading.get_ident())
    return describe()


def describe() -> dict:
    return {"arch": _current["arch"], "threads": _current["threads"]}


def on_reset(hook) -> None:
    """Register a callable run whenever Taichi is reset (e.g. to drop cached kernels)."""
    _reset_hooks.append(hook)
