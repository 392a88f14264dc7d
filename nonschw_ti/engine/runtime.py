"""Lazy, explicit Taichi initialisation (never at import; importing this module does not import Taichi).

``ensure(arch, threads)`` initialises Taichi once in the calling thread with float64,
``fast_math=False`` and a fixed CPU thread count; asking again for the same (arch, threads)
is free, asking for different ones resets Taichi (compiled kernels are rebuilt lazily).
Taichi's banners on stdout are discarded (``nonschw_ti._taichi``) so that ``--json`` output stays clean.
"""
from __future__ import annotations

import logging
import os
import pathlib
import stat
import tempfile
import threading

from ..errors import NonschwError

LOG = logging.getLogger(__name__)
#: Where ``api.propagate`` says which kernel it builds and how long that took (records with the
#: extra fields ``phase`` = "start" | "done", ``kernel`` and, when done, ``seconds``); the command
#: line prints them as one line.
BUILD_LOG = logging.getLogger("nonschw_ti.build")

ARCHES = ("cpu", "cuda")
_current: dict = {"arch": None, "threads": None, "thread": None}
_reset_hooks: list = []


def default_threads() -> int:
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not Linux
        return max(1, os.cpu_count() or 1)


#: The lane counts a CPU kernel may be compiled for (orbits per thread, as ti.Vector lanes).
LANES = (1, 2, 4, 8)
#: The default on the CPU, from ``nonschw-ti bench``'s lane sweep on a 2-core AMD EPYC (AVX2):
#: one thread, 64 orbits, S4 two-particle FLI 0.88e6 / 2.1e6 / 3.4e6 / 4.3e6 orbit-steps/s at
#: W = 1 / 2 / 4 / 8 (8 lanes are two AVX2 registers per value, which hides latency).
DEFAULT_LANES = 8


_chosen = {"lanes": None}


def choose_lanes(lanes: int | None) -> None:
    """Set this process's default lane count (``--lanes``); None goes back to the default."""
    if lanes is not None and lanes not in LANES:
        raise NonschwError(f"--lanes {lanes} must be one of {', '.join(map(str, LANES))}")
    _chosen["lanes"] = lanes


def default_lanes(arch: str = "cpu", per_thread: float | None = None, most: int | None = None) -> int:
    """Orbits per thread: ``choose_lanes``'s, else ``NONSCHW_TI_LANES`` if set, else DEFAULT_LANES
    (or ``most``, an indicator's ``Indicator.lanes``) on the CPU, halved while it exceeds
    ``per_thread`` (the orbits each thread gets: one orbit runs on one lane, compiled in half the
    time, at the same speed); 1 on CUDA (lanes are a CPU idea: a GPU thread carries one orbit).
    The results never depend on it."""
    if arch != "cpu":
        return 1
    if _chosen["lanes"] is not None:
        return _chosen["lanes"]
    text = os.environ.get("NONSCHW_TI_LANES")
    if text is not None:
        if text.strip() not in tuple(map(str, LANES)):
            raise NonschwError(f"NONSCHW_TI_LANES = {text!r} must be one of {', '.join(map(str, LANES))}")
        return int(text)
    lanes = DEFAULT_LANES if most is None else min(DEFAULT_LANES, int(most))
    while per_thread is not None and lanes > 1 and lanes > per_thread:
        lanes //= 2
    return lanes


#: The TI_ARCH values that mean each of our arches (Taichi's names, and ours).
TI_ARCH_NAMES = {"cpu": ("cpu", "x64", "arm64"), "cuda": ("cuda",)}


def max_threads() -> int:
    """The most CPU threads a run may ask for: 16 per core, at least 256 (each Taichi thread
    reserves a stack; thousands exhaust a memory limit long before they could help)."""
    return max(256, 16 * (os.cpu_count() or 1))


def _check_environment(arch: str) -> None:
    """Refuse, in one line, the Taichi environment variables that ``ti.init`` would obey over our
    arguments or fail on. TI_ARCH overrides the arch asked for (and Taichi aborts the process on
    a name it does not know): one meaning the arch asked for is dropped, any other refused. An
    offline cache folder (TI_OFFLINE_CACHE_FILE_PATH) must be one that can be made and written;
    where the default one (under HOME) cannot, a private one in the temporary folder is used
    (one warning)."""
    env_arch = os.environ.get("TI_ARCH")
    if env_arch is not None:
        name = env_arch.strip().lower()
        if name in TI_ARCH_NAMES[arch]:
            del os.environ["TI_ARCH"]  # it asks for what the arch argument does
        else:
            other = next((a for a, names in TI_ARCH_NAMES.items() if name in names), None)
            why = (f"would override arch {arch!r} (give arch {other!r} instead)" if other
                   else f"is not an arch ({', '.join(n for names in TI_ARCH_NAMES.values() for n in names)})")
            raise NonschwError(f"the environment's TI_ARCH={env_arch!r} {why}: unset TI_ARCH")
    cache = os.environ.get("TI_OFFLINE_CACHE_FILE_PATH")
    if cache:
        problem = _unwritable(pathlib.Path(cache))
        if problem:
            raise NonschwError(f"TI_OFFLINE_CACHE_FILE_PATH={cache!r}: Taichi cannot keep its kernel cache there "
                               f"({problem}); set it to a writable folder or unset it")
        _refuse_untrusted(pathlib.Path(cache), "TI_OFFLINE_CACHE_FILE_PATH")
        return
    xdg = os.environ.get("XDG_CACHE_HOME")
    home = xdg or os.path.join(os.environ.get("HOME", ""), ".cache")
    default = pathlib.Path(home, "taichi", "ticache")  # (where Taichi puts it then)
    problem = _unwritable(default)
    if problem:  # (a read-only HOME: Taichi would crash the process at its exit, writing there)
        private = _private_cache()
        os.environ["TI_OFFLINE_CACHE_FILE_PATH"] = str(private)
        LOG.warning("Taichi's kernel cache %s cannot be written (%s); using %s (set TI_OFFLINE_CACHE_FILE_PATH "
                    "to choose)", default, problem, private)
        return
    _refuse_untrusted(default, "XDG_CACHE_HOME" if xdg else "HOME")


def untrusted(folder: pathlib.Path) -> str | None:
    """Why compiled kernels in ``folder`` could have been put there by another user, None if
    they could not: the folder must be a real folder of this user's that neither others nor a
    group other than the user's own can write, and each folder above it (as given and as the
    links resolve) must belong to this user or root and be writable by nobody else, unless it
    is sticky (like /tmp: others cannot rename or replace what is ours in it). Like ssh's
    StrictModes, for a cache whose files Taichi loads and runs as code."""
    uid, gid = os.getuid(), os.getgid()

    def loose(info) -> bool:
        return bool(info.st_mode & stat.S_IWOTH or (info.st_mode & stat.S_IWGRP and info.st_gid != gid))

    try:
        real = folder.resolve(strict=True)
        info = os.stat(real)
        if not stat.S_ISDIR(info.st_mode):
            return "is not a folder"
        if info.st_uid != uid:
            return f"belongs to user {info.st_uid}, not to you (user {uid})"
        if loose(info):
            return f"can be written by other users (mode {stat.S_IMODE(info.st_mode):o})"
        above = {*pathlib.Path(os.path.abspath(folder)).parents, *real.parents}
        for parent in sorted(above, key=lambda p: len(p.parts)):
            info = os.stat(parent)
            if info.st_uid not in (uid, 0):
                return f"lies in {parent}, which belongs to user {info.st_uid}"
            if loose(info) and not info.st_mode & stat.S_ISVTX:
                return f"lies in {parent}, which other users can write (mode {stat.S_IMODE(info.st_mode):o})"
    except OSError as exc:
        return exc.strerror or type(exc).__name__
    return None


def _refuse_untrusted(folder: pathlib.Path, source: str) -> None:
    problem = untrusted(folder)
    if problem:
        raise NonschwError(f"Taichi's kernel cache {folder} (from {source}) {problem}: another user could put code "
                           f"there that runs as you; make it private (chmod go-w) or set TI_OFFLINE_CACHE_FILE_PATH "
                           f"to a folder of your own")


def _private_cache() -> pathlib.Path:
    """A kernel cache folder of this user's own in the temporary folder: made 0700, or one that
    exists already as a real folder owned by this user that nobody else can write (a cache
    someone else could fill would run their code)."""
    folder = pathlib.Path(tempfile.gettempdir(), f"nonschw-ti-ticache-{os.getuid()}")
    try:
        folder.mkdir(mode=0o700, exist_ok=True)
        info = os.lstat(folder)
    except OSError as exc:
        raise NonschwError(f"no folder for Taichi's kernel cache: {folder} ({exc.strerror}); set "
                           f"TI_OFFLINE_CACHE_FILE_PATH to a writable folder") from None
    if not stat.S_ISDIR(info.st_mode) or info.st_uid != os.getuid() or info.st_mode & 0o022:
        raise NonschwError(f"{folder} is not a private folder of this user's; set TI_OFFLINE_CACHE_FILE_PATH "
                           f"to a writable folder for Taichi's kernel cache")
    return folder


def _unwritable(folder: pathlib.Path) -> str | None:
    """Why ``folder`` cannot be made or written (the OS's words), None if it can."""
    try:
        folder.mkdir(mode=0o700, parents=True, exist_ok=True)  # (a new cache: this user's alone)
        with tempfile.TemporaryFile(dir=folder):
            pass
    except OSError as exc:
        return exc.strerror or type(exc).__name__
    return None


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
    if threads > max_threads():
        raise NonschwError(f"threads = {threads}: at most {max_threads()} on this machine "
                           f"({os.cpu_count()} cores; more threads only cost memory)")
    if (_current["arch"], _current["threads"], _current["thread"]) == (arch, threads, threading.get_ident()):
        return describe()
    _check_environment(arch)
    from .._taichi import quiet_stdout, ti  # (imported here: the command line reads this module without Taichi)

    ti.set_logging_level(ti.CRITICAL)  # e.g. "libcuda.so not found" is reported by us, in one line
    if _current["arch"] is not None:
        with quiet_stdout():
            ti.reset()
        for hook in _reset_hooks:
            hook()
    try:
        with quiet_stdout():
            # advanced_optimization=False: Taichi's own IR passes add compile time (about 2x with
            # lanes) but nothing to the speed (LLVM optimises the kernels) nor to the results
            ti.init(arch=getattr(ti, arch), default_fp=ti.f64, default_ip=ti.i32, fast_math=False,
                    cpu_max_num_threads=threads, log_level=ti.CRITICAL, enable_fallback=False,
                    advanced_optimization=False)
        got, why = ti.lang.impl.current_cfg().arch, None
    except Exception as exc:  # Taichi raises various types when a backend is missing
        got, why = None, (str(exc).strip().splitlines() or [type(exc).__name__])[-1]
    finally:
        ti.set_logging_level(ti.ERROR)
    if got != getattr(ti, arch):
        _current.update(arch=None, threads=None, thread=None)
        if arch == "cpu" and why:  # (the CPU is always there: Taichi itself could not start)
            memory = " (too little memory: a ulimit -v or a container's limit?)" if "memory" in why.lower() else ""
            raise NonschwError(f"Taichi could not start on the CPU: {why}{memory}")
        raise NonschwError(f"arch {arch!r} is not available on this machine")
    _current.update(arch=arch, threads=threads, thread=threading.get_ident())
    return describe()


def describe() -> dict:
    return {"arch": _current["arch"], "threads": _current["threads"]}


def on_reset(hook) -> None:
    """Register a callable run whenever Taichi is reset (e.g. to drop cached kernels)."""
    _reset_hooks.append(hook)
