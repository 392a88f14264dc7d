"""The documentation site, built once per test session and shared by ``tests/test_docs.py`` (the
build is strict) and ``tests/products/test_notebooks.py`` (the gallery: the build executes every
``examples/*.ipynb`` through mkdocs-jupyter, and that test reads their outputs on the rendered
pages, so each notebook runs once in the suite, not once for the site and again for a test).

The build is the user's command (``python -m mkdocs build --strict``) with two settings of its
own: the kernel is this interpreter (a kernel spec named ``python3``, the notebooks' kernel, first
on ``JUPYTER_PATH``, not whatever 'python3' names on the machine), and ``TMPDIR`` is an empty
folder, so what is in it afterwards is what the build and the notebooks left behind.
"""
from __future__ import annotations

import dataclasses
import html.parser
import os
import pathlib
import re
import subprocess
import sys
import time

ROOT = pathlib.Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples"
#: A hang guard for the whole build, the notebooks included (seconds), not a speed target: the
#: build takes about 40 s on 2 cores.
BUILD_TIMEOUT_S = 900
_ANSI = re.compile(r"\x1b\[[0-9;]*m")  # (the colours of a failing cell's traceback)


@dataclasses.dataclass(frozen=True)
class Site:
    path: pathlib.Path
    returncode: int
    stderr: str  # without colour codes
    wall_s: float
    #: The entries of the build's (empty) TMPDIR after it.
    left_in_tmp: list[str]
    #: The entries of examples/ (the notebooks' working folder) that were not there before.
    left_in_examples: list[str]

    def outputs(self, notebook: str) -> NotebookOutputs:
        """The outputs on the rendered page of ``examples/NOTEBOOK.ipynb``."""
        parser = NotebookOutputs()
        parser.feed((self.path / "examples" / notebook / "index.html").read_text(encoding="utf-8"))
        parser.close()
        return parser


_BUILT: list[Site] = []


def built_site(tmp_path_factory) -> Site:
    """The site, built on the first call of the session (the later ones return it)."""
    if not _BUILT:
        _BUILT.append(_build(tmp_path_factory.mktemp("docs")))
    return _BUILT[0]


def _build(folder: pathlib.Path) -> Site:
    from ipykernel.kernelspec import write_kernel_spec

    jupyter, tmp = folder / "jupyter", folder / "tmp"
    write_kernel_spec(path=str(jupyter / "kernels" / "python3"))  # (sys.executable -m ipykernel_launcher)
    tmp.mkdir()
    env = {**os.environ, "TMPDIR": str(tmp), "NO_MKDOCS_2_WARNING": "1",
           "JUPYTER_PATH": os.pathsep.join(filter(None, [str(jupyter), os.environ.get("JUPYTER_PATH")]))}
    before = set(os.listdir(EXAMPLES))
    t0 = time.perf_counter()
    proc = subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict", "-q", "-f", str(ROOT / "mkdocs.yml"),
                           "-d", str(folder / "site")], cwd=ROOT, env=env, capture_output=True, text=True,
                          timeout=BUILD_TIMEOUT_S)
    wall = time.perf_counter() - t0
    print(f"docs build with the notebooks: {wall:.1f} s")
    return Site(folder / "site", proc.returncode, _ANSI.sub("", proc.stderr), wall, sorted(os.listdir(tmp)),
                sorted(set(os.listdir(EXAMPLES)) - before))


class NotebookOutputs(html.parser.HTMLParser):
    """The outputs of a page mkdocs-jupyter rendered (nbconvert's lab template): the text of each
    ``text/plain`` output (printed or displayed), in order, the ``stderr`` outputs (warnings) and
    the number of PNG images."""

    _KINDS = {"text/plain": "texts", "application/vnd.jupyter.stderr": "stderr"}

    def __init__(self):
        super().__init__(convert_charrefs=True)
        self.texts: list[str] = []
        self.stderr: list[str] = []
        self.images = 0
        self._open: list[str] = []  # the element's tags from the output's own one down
        self._kind = None

    def handle_starttag(self, tag, attrs):
        attrs = dict(attrs)
        if self._kind is not None:
            self._open.append(tag)
        elif attrs.get("data-mime-type") in self._KINDS:
            self._kind, self._open = self._KINDS[attrs["data-mime-type"]], [tag]
            getattr(self, self._kind).append("")
        if tag == "img" and (attrs.get("src") or "").startswith("data:image/png;base64,"):
            self.images += 1
            if self._open and self._open[-1] == "img":  # (a void element: no end tag)
                self._open.pop()

    def handle_endtag(self, tag):
        if self._kind is None:
            return
        while self._open and self._open.pop() != tag:
            pass  # (an element left open in the markup)
        if not self._open:
            self._kind = None

    def handle_data(self, data):
        if self._kind is not None:
            getattr(self, self._kind)[-1] += data

    @property
    def text(self) -> str:
        return "\n".join(self.texts)
