"""An exclusive lock on a scan's output, so that two runs never write the same journal."""
from __future__ import annotations

import fcntl
import os
import pathlib

from ..errors import NonschwError
from ..files import open_regular


class LockedError(NonschwError):
    """The output is being written by another scan."""


#: Outputs this process holds the lock of (its own reads of them are not "being written by another").
_HELD: set = set()


class OutputLock:
    """An exclusive lock on ``path.lock`` (released by the OS if the process dies); the lock file
    names the holder's pid."""

    def __init__(self, path: pathlib.Path):
        self.path = path.with_name(path.name + ".lock")
        # never through a planted link or FIFO: the lock file is a regular file of ours or new
        self._fh = os.fdopen(open_regular(self.path, os.O_RDWR | os.O_CREAT, "the lock file"), "a+")
        try:
            fcntl.flock(self._fh.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            self._fh.seek(0)
            holder = self._fh.read().strip() or "another process"
            self._fh.close()
            raise LockedError(f"{path} is being written by another scan ({holder}); wait for it or stop it") from None
        self._fh.seek(0)
        self._fh.truncate()
        self._fh.write(f"pid {os.getpid()}")
        self._fh.flush()
        _HELD.add(self.path.resolve())

    def release(self) -> None:
        _HELD.discard(self.path.resolve())
        fcntl.flock(self._fh.fileno(), fcntl.LOCK_UN)
        self._fh.close()
        try:
            os.unlink(self.path)
        except OSError:
            pass

    def __enter__(self) -> "OutputLock":
        return self

    def __exit__(self, *exc) -> None:
        self.release()


def is_locked(path: pathlib.Path) -> bool:
    """True while another scan holds the lock of output ``path`` (it is being written right now)."""
    lock_path = path.with_name(path.name + ".lock")
    if lock_path.resolve() in _HELD:
        return False
    try:
        fh = open(lock_path, "r")
    except OSError:
        return False
    with fh:
        try:
            fcntl.flock(fh.fileno(), fcntl.LOCK_SH | fcntl.LOCK_NB)
        except BlockingIOError:
            return True
        fcntl.flock(fh.fileno(), fcntl.LOCK_UN)
    return False
