"""What this machine lets a run use, read before the run asks for it: the memory it may still take
(the least of the memory available, this process's address-space and data limits, and its
cgroup's limit) and the cores it may run on. Sizes a user controls are checked against these
before anything is allocated (``scan.spec_toml``, ``scan.distributed``), so a run too large for
the machine is refused in one line instead of being killed part way."""
from __future__ import annotations

import os
import pathlib

#: Where nothing can be read (not Linux): assume this much.
UNKNOWN_MEMORY = 8 << 30


def _meminfo_available() -> int | None:
    try:
        with open("/proc/meminfo") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    return None


def _status_bytes(field: str) -> int:
    """A size from /proc/self/status (VmSize, VmData), 0 where it cannot be read."""
    try:
        with open("/proc/self/status") as fh:
            for line in fh:
                if line.startswith(field + ":"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    return 0


def _rlimit_room() -> tuple[int | None, str]:
    """Room under this process's address-space and data limits (ulimit -v, -d), None if unlimited."""
    try:
        import resource
    except ImportError:  # pragma: no cover - not Unix
        return None, ""
    best, why = None, ""
    for name, used in (("RLIMIT_AS", "VmSize"), ("RLIMIT_DATA", "VmData")):
        kind = getattr(resource, name, None)
        if kind is None:
            continue
        soft = resource.getrlimit(kind)[0]
        if soft == resource.RLIM_INFINITY:
            continue
        room = max(0, soft - _status_bytes(used))
        if best is None or room < best:
            best, why = room, f"the process limit {name.split('_')[1].lower()} ({soft / 2**30:.3g} GiB)"
    return best, why


def _cgroup_room() -> int | None:
    """Room under this process's cgroup (v2) memory limit, None where there is none."""
    try:
        rel = next(line.split(":", 2)[2].strip() for line in open("/proc/self/cgroup") if line.startswith("0::"))
        folder = pathlib.Path("/sys/fs/cgroup") / rel.lstrip("/")
        limit = (folder / "memory.max").read_text().strip()
        if limit == "max":
            return None
        return max(0, int(limit) - int((folder / "memory.current").read_text().strip()))
    except (OSError, ValueError, StopIteration):
        return None


def memory_room() -> tuple[int, str]:
    """(bytes this process may still allocate, what sets that bound, in words)."""
    found = []
    available = _meminfo_available()
    if available is not None:
        found.append((available, "the memory available"))
    room, why = _rlimit_room()
    if room is not None:
        found.append((room, why))
    cgroup = _cgroup_room()
    if cgroup is not None:
        found.append((cgroup, "the cgroup's memory limit"))
    return min(found) if found else (UNKNOWN_MEMORY, "an assumed 8 GiB (nothing could be read)")


def cores() -> int:
    """The cores this process may run on."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not Linux
        return max(1, os.cpu_count() or 1)


def gib(n: float) -> str:
    return f"{n / 2**30:.3g} GiB"
