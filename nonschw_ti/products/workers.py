"""The products of a run written by a helper process started before the run, warmed up while it computes.

A command that will write a run's products (the .rrd and the PNG/PDF figure) starts one helper
process (``Writers``) first, before it imports Taichi. While the command builds kernels and
steps orbits, the helper imports the writers, rerun-sdk and matplotlib, and logs a throwaway
recording into memory (rerun's first use costs about as much as its import), then waits for one
request on its standard input. It draws no throwaway figure: that cost 0.5 s of a core the run
needs and saved 0.1 s of the real figure. It imports no pandas either (``_WithoutPandas``).
Once the run is stored, the command checks every output path (``writing.check_products``) and
hands the journal's path to the helper, which writes the products, answers, and exits without
tearing rerun and matplotlib down (0.3 s). A helper that is missing or fails unexpectedly is
replaced by the same writer in the command's own process, so the products never depend on it;
a refused output (a bad path, a foreign file) is reported as it would be in-process.

The helper cannot outlive the command: it exits at the end of its standard input (the command
closing it, or dying), on Linux also by a parent-death signal, and ``Writers.close`` ends it
if it is still running.

    python -m nonschw_ti.products.workers
"""
from __future__ import annotations

import importlib.abc
import json
import os
import subprocess
import sys

from .._children import die_with_parent
from ..errors import NonschwError

#: Seconds the helper may take to write the products (a full map's figure takes a few seconds).
WRITE_TIMEOUT_S = 600.0


def _warm_up() -> None:
    """Import the writers' libraries and use rerun once, on throwaway data kept in memory."""
    import numpy as np

    from . import writing  # noqa: F401  (the writers and their checks)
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
    _pyplot()
    import matplotlib.backends.backend_pdf  # noqa: F401  (the PDF writer's imports; a throwaway figure
    # would cost 0.5 s of a core the run needs and save 0.1 s of the real one)


class _WithoutPandas(importlib.abc.MetaPathFinder):
    """Makes ``import pandas`` fail in the helper: pyarrow imports pandas on its first array
    (rerun's first log; 0.27 s), only to recognise pandas objects, and nothing the helper writes
    holds any (``test_workers`` checks its products against the command's own)."""

    def find_spec(self, name, path=None, target=None):
        if name == "pandas" or name.startswith("pandas."):
            raise ModuleNotFoundError(f"{name} is not imported by the products' helper", name=name)
        return None


def main() -> int:
    """The helper: warm up, then write the products of the run named on stdin (one JSON line
    {"mcap": PATH, "plots": bool, "style": NAME}); answer one JSON line {"ok": {...}} or {"refused": "one line"}."""
    sys.meta_path.insert(0, _WithoutPandas())
    try:
        _warm_up()
    except Exception:  # pragma: no cover - a failed warm-up only costs the time it saves
        pass
    line = sys.stdin.readline()
    if not line.strip():
        return 0  # nothing asked: the command ended or wrote nothing
    request = json.loads(line)
    from .writing import write_products

    try:
        answer = {"ok": write_products(request["mcap"], plots=bool(request["plots"]), checked=True,
                                       style=str(request.get("style", "screen")))}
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

    def write(self, mcap, *, plots: bool = True, style: str = "screen") -> dict:
        """Write the run's products: {"rrd": path, "figures": [paths]} (no figures without ``plots``;
        in ``style``, ``plots.STYLES``)."""
        from .writing import check_products, write_products

        check_products(mcap, plots=plots)
        answer = self._answer() if self._ask(str(mcap), plots, style) else None
        if answer is None:  # no helper, or it failed: the same writer here
            answer = {"ok": write_products(mcap, plots=plots, checked=True, style=style)}
        if "refused" in answer:
            raise NonschwError(answer["refused"])
        return answer["ok"]

    def _ask(self, mcap: str, plots: bool, style: str) -> bool:
        proc = self.proc
        if proc is None or proc.poll() is not None:
            return False
        try:
            proc.stdin.write(json.dumps({"mcap": mcap, "plots": plots, "style": style}) + "\n")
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
    code = main()
    sys.stdout.flush()
    os._exit(code)  # (the products are written and answered for: no teardown of rerun and matplotlib, 0.3 s)
