"""The products of a run written by a helper process started before the run, warmed up while it computes.

A command that will write a run's products (the .rrd and the PNG/PDF figure) starts one helper
process (``Writers``) before it computes. The helper imports rerun-sdk and matplotlib and writes
a throwaway recording and figure into memory (their first use costs about as much as their
import: 0.5 s for rerun's archetypes, 0.3 s for matplotlib's fonts and backends) while the
command builds kernels and steps orbits, then waits for one request on its standard input. Once
the run is stored, the command checks every output path (``reproduce.check_products``) and hands
the journal's path to the helper, which writes the products. A helper that is missing or fails
unexpectedly is replaced by the same writer in the command's own process, so the products never
depend on it; a refused output (a bad path, a foreign file) is reported as it would be in-process.

The helper cannot outlive the command: it exits at the end of its standard input (the command
closing it, or dying), on Linux also by a parent-death signal, and ``Writers.close`` ends it
if it is still running.

    python -m nonschw_ti.products.workers
"""
from __future__ import annotations

import io
import json
import os
import subprocess
import sys

from .._children import die_with_parent
from ..errors import NonschwError

#: Seconds the helper may take to write the products (a full map's figure takes a few seconds).
WRITE_TIMEOUT_S = 600.0


def _warm_up() -> None:
    """Import and first use of the writers' libraries, on throwaway data kept in memory."""
    import numpy as np

    from . import reproduce  # noqa: F401  (the writers and their checks)
    from .plots import _pyplot
    from .recording import _rr

    rr, rrb = _rr()
    rec = rr.RecordingStream("nonschw-ti-warm-up", make_default=False, make_thread_default=False)
    sink = rec.memory_recording()  # (kept until the end: a dropped sink warns)
    rec.log("text", rr.TextDocument("# warm-up", media_type=rr.MediaType.MARKDOWN), static=True)
    rec.log("points", rr.Points2D(np.zeros((2, 2)), radii=-1.0, colors=[(0, 0, 0)], labels=["a", "b"]), static=True)
    rec.log("lines", rr.LineStrips2D([[[0.0, 0.0], [1.0, 1.0]]], radii=-0.5), static=True)
    rec.send_columns("scalars", indexes=[rr.TimeColumn("w", sequence=[0, 1])],
                     columns=rr.Scalars.columns(scalars=np.zeros(2)))
    rec.send_blueprint(rrb.Blueprint(rrb.Horizontal(rrb.Spatial2DView(origin="points"),
                                                    rrb.TextDocumentView(origin="text"))))
    sink.drain_as_bytes()
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(2.0, 2.0), constrained_layout=True)
    mesh = ax.pcolormesh(np.zeros((2, 2)))
    fig.colorbar(mesh, ax=ax)
    ax.plot([0, 1], [0, 1], "x", label="warm-up")
    ax.legend(fontsize="x-small")
    ax.set_title("warm-up", fontsize=9)
    for fmt in ("png", "pdf"):
        fig.savefig(io.BytesIO(), format=fmt, dpi=150)
    plt.close(fig)


def main() -> int:
    """The helper: warm up, then write the products of the run named on stdin (one JSON line
    {"mcap": PATH, "plots": bool}); answer one JSON line {"ok": {...}} or {"refused": "one line"}."""
    try:
        _warm_up()
    except Exception:  # pragma: no cover - a failed warm-up only costs the time it saves
        pass
    line = sys.stdin.readline()
    if not line.strip():
        return 0  # nothing asked: the command ended or wrote nothing
    request = json.loads(line)
    from .reproduce import write_products

    try:
        answer = {"ok": write_products(request["mcap"], plots=bool(request["plots"]), checked=True)}
    except NonschwError as exc:
        answer = {"refused": str(exc)}
    sys.stdout.write(json.dumps(answer) + "\n")
    sys.stdout.flush()
    return 0


class Writers:
    """The helper process of one command (module doc); a context manager."""

    def __init__(self, helper: bool = True):
        self.proc: subprocess.Popen | None = None
        if not helper:
            return
        env = dict(os.environ, TI_SKIP_VERSION_CHECK="ON")
        try:
            self.proc = subprocess.Popen(
                [sys.executable, "-m", "nonschw_ti.products.workers"], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                stderr=subprocess.DEVNULL, text=True, env=env,
                preexec_fn=die_with_parent if sys.platform.startswith("linux") else None)
        except OSError:
            self.proc = None  # written in-process instead

    def __enter__(self) -> "Writers":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def write(self, mcap, *, plots: bool = True) -> dict:
        """Write the run's products: {"rrd": path, "figures": [paths]} (no figures without ``plots``)."""
        from .reproduce import check_products, write_products

        check_products(mcap, plots=plots)
        answer = self._answer() if self._ask(str(mcap), plots) else None
        if answer is None:  # no helper, or it failed: the same writer here
            answer = {"ok": write_products(mcap, plots=plots, checked=True)}
        if "refused" in answer:
            raise NonschwError(answer["refused"])
        return answer["ok"]

    def _ask(self, mcap: str, plots: bool) -> bool:
        proc = self.proc
        if proc is None or proc.poll() is not None:
            return False
        try:
            proc.stdin.write(json.dumps({"mcap": mcap, "plots": plots}) + "\n")
            proc.stdin.close()
            proc.stdin = None  # (so that communicate() only reads)
            return True
        except OSError:
            return False

    def _answer(self) -> dict | None:
        proc = self.proc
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
        """End the helper if it is still running (one that was never asked has nothing left to do)."""
        proc = self.proc
        if proc is None:
            return
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        for stream in (proc.stdin, proc.stdout):
            if stream is not None and not stream.closed:
                stream.close()


if __name__ == "__main__":
    sys.exit(main())
