"""An exclusive lock on a scan's output, so that two runs never write the same journal."""
from __future__ import annotations

import fcntl
import os
import pathlib

from ..errors import NonschwError


class LockedError(NonschwError):
    """The output is being written by another scan."""


class OutputLock:
    """An exclusive lock on ``path.lock`` (released by the OS if the process dies); the lock file
    names the holder's pid."""

    def __init__(self, path: pathlib.Path):
        self.path = path.with_name(path.name + ".lock")
        self._fh = open(self.path, "a+")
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

    def release(self) -> None:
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
