"""What every dataset records about how it was made: the resolved spec and its digest, the
versions, the commit, the machine, arch and threads, and when it ran (the /scan/meta message)."""
from __future__ import annotations

import datetime
import json
import pathlib
import platform
import subprocess

import numpy

from .._taichi import TAICHI_VERSION
from .._version import __version__
from ..engine import runtime
from ..indicators import carrier
from . import journal
from .spec import ScanSpec


def utc_now() -> str:
    return datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds")


def git_commit() -> str:
    """The commit of the source checkout the package runs from ('' if none), '+dirty' if modified."""
    here = pathlib.Path(__file__).resolve().parents[2]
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
    """The versions that determine the numbers: this package, Taichi, NumPy, Python, the platform."""
    return {"package_version": __version__, "taichi_version": TAICHI_VERSION, "numpy_version": numpy.__version__,
            "python_version": platform.python_version(),
            "platform": f"{platform.system()} {platform.machine()} {platform.processor() or ''}".strip()}


def meta_message(spec: ScanSpec, *, tile_size: int, arch: str, threads: int, started: str,
                 finished: str = "", complete: bool = False, state: str = "running", resumed: int = 0,
                 n_tiles: int | None = None, extended_from: str = ""):
    """The /scan/meta message of a run of ``spec``: ``n_tiles`` is the tiles it holds when done
    (a dense scan's by default; a refined map's is known at its end, 0 until then)."""
    if n_tiles is None:
        n_tiles = -(-spec.n_orbits // tile_size) if spec.refine is None else 0
    return journal.new_message(
        "ScanMeta", name=spec.name, kind=spec.kind, description=spec.description,
        spec_json=json.dumps(spec.resolved(), sort_keys=True), spec_toml=spec.source, spec_digest=spec.digest(),
        preset=spec.preset or "", axis_names=[a.name for a in spec.axes], grid_shape=list(spec.grid_shape),
        n_orbits=spec.n_orbits, tile_size=tile_size, n_tiles=n_tiles, git_commit=git_commit(),
        arch=arch, threads=threads, started=started, finished=finished, complete=complete, state=state,
        resumed=resumed, extended_from=extended_from, lanes=runtime.default_lanes(arch, None, carrier(spec.method).lanes if spec.kind == "fli" else None),
        **versions(), **journal.system_fields(spec.model, spec.kernel_options()))
