"""What every dataset records about how it was made."""
from __future__ import annotations

import datetime
import pathlib
import platform
import subprocess


def utc_now() -> str:
    return datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds")


def git_commit() -> str:
    """The commit of the source checkout the package runs from ('' if none), '+dirty' if modified."""
    here = pathlib.Path(__file__).resolve().parent.parent
    if not (here / ".git").exists():
        return ""
    try:
        commit = subprocess.run(["git", "-C", str(here), "rev-parse", "HEAD"], capture_output=True,
                                text=True, timeout=10).stdout.strip()
        dirty = subprocess.run(["git", "-C", str(here), "status", "--porcelain", "--untracked-files=no"],
                               capture_output=True, text=True, timeout=10).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return ""
    return commit + ("+dirty" if commit and dirty else "")


def versions() -> dict:
    import numpy

    from . import __version__

    try:
        from .runtime import _quiet_import

        ti_version = ".".join(map(str, _quiet_import().__version__))
    except Exception:  # pragma: no cover
        ti_version = "unknown"
    return {"package_version": __version__, "taichi_version": ti_version, "numpy_version": numpy.__version__,
            "python_version": platform.python_version(),
            "platform": f"{platform.system()} {platform.machine()} {platform.processor() or ''}".strip()}
