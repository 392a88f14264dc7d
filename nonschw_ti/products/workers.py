"""Product writers in helper processes, started before a run so that their imports do not wait.

A command that will write a run's products (the .rrd and the PNG/PDF figure) starts one helper
process per part (``Writers``) before it computes: each imports its libraries (rerun-sdk,
matplotlib: about 0.5-1 s each) while the command builds kernels and steps orbits, then waits
for one request on its standard input. Once the run is stored, the command checks every output
path (``reproduce.check_products``), hands the journal's path to the helpers, and they write
their parts at the same time. A helper that is missing or fails unexpectedly is replaced by the
same writer in the command's own process, so the products never depend on the helpers; a refused
output (a bad path, a foreign file) is reported as it would be in-process.

The helpers cannot outlive the command: each exits at the end of its standard input (the
command closing it, or dying), on Linux also by a parent-death signal, and ``Writers.close``
ends any still running.

    python -m nonschw_ti.products.workers PART     (PART: recording | figures)
"""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys

from ..errors import NonschwError

PARTS = ("recording", "figures")
#: Seconds a helper may take to write its part (a full map's figure takes a few seconds).
WRITE_TIMEOUT_S = 600.0


def _preload(part: str) -> None:
    from . import reproduce  # noqa: F401  (the writers and their checks)

    if part == "figures":
        from .plots import _pyplot

        _pyplot()
    else:
        from .recording import _rr

        _rr()


def _write_part(part: str, mcap: str) -> dict:
    from .reproduce import write_products

    return write_products(mcap, plots=part == "figures", rrd=part == "recording", checked=True)


def main(argv: list[str] | None = None) -> int:
    """The helper: preload PART's libraries, then write PART of the run named on stdin (one JSON
    line {"mcap": PATH}); answer one JSON line {"ok": {...}} or {"refused": "one line"}."""
    part = (argv or sys.argv[1:])[0]
    _preload(part)
    line = sys.stdin.readline()
    if not line.strip():
        return 0  # nothing asked: the command ended or wrote nothing
    request = json.loads(line)
    try:
        answer = {"ok": _write_part(part, request["mcap"])}
    except NonschwError as exc:
        answer = {"refused": str(exc)}
    sys.stdout.write(json.dumps(answer) + "\n")
    sys.stdout.flush()
    return 0


def _die_with_parent() -> None:  # pragma: no cover - runs in the child between fork and exec
    try:
        import ctypes

        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass


class Writers:
    """The helper processes of one command (module doc); a context manager."""

    def __init__(self, parts=PARTS):
        self.procs: dict[str, subprocess.Popen] = {}
        env = dict(os.environ, TI_SKIP_VERSION_CHECK="ON")
        for part in parts:
            try:
                self.procs[part] = subprocess.Popen(
                    [sys.executable, "-m", "nonschw_ti.products.workers", part], stdin=subprocess.PIPE,
                    stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True, env=env,
                    preexec_fn=_die_with_parent if sys.platform.startswith("linux") else None)
            except OSError:
                pass  # written in-process instead

    def __enter__(self) -> "Writers":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def write(self, mcap, *, plots: bool = True) -> dict:
        """Write the run's products: {"rrd": path, "figures": [paths]} (no figures without ``plots``)."""
        from .reproduce import check_products, write_products

        check_products(mcap, plots=plots)
        parts = ["recording"] + (["figures"] if plots else [])
        asked = [p for p in parts if self._ask(p, str(mcap))]
        out: dict = {}
        for part in parts:
            answer = self._answer(part) if part in asked else None
            if answer is None:  # no helper, or it failed: the same writer here
                answer = {"ok": write_products(mcap, plots=part == "figures", rrd=part == "recording", checked=True)}
            if "refused" in answer:
                raise NonschwError(answer["refused"])
            out.update(answer["ok"])
        return out

    def _ask(self, part: str, mcap: str) -> bool:
        proc = self.procs.get(part)
        if proc is None or proc.poll() is not None:
            return False
        try:
            proc.stdin.write(json.dumps({"mcap": mcap}) + "\n")
            proc.stdin.close()
            proc.stdin = None  # (so that communicate() only reads)
            return True
        except OSError:
            return False

    def _answer(self, part: str) -> dict | None:
        proc = self.procs[part]
        try:
            text, _ = proc.communicate(timeout=WRITE_TIMEOUT_S)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.communicate()
            return None
        lines = [ln for ln in (text or "").splitlines() if ln.strip()]
        if proc.returncode != 0 or not lines:
            return None
        try:
            return json.loads(lines[-1])
        except json.JSONDecodeError:
            return None

    def close(self) -> None:
        """End every helper still running (one that was never asked has nothing left to do)."""
        for proc in self.procs.values():
            if proc.poll() is None:
                proc.kill()
                proc.wait()
            for stream in (proc.stdin, proc.stdout):
                if stream is not None and not stream.closed:
                    stream.close()


if __name__ == "__main__":
    sys.exit(main())
