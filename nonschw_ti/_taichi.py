"""Taichi, imported quietly: no network version check, no banner on stdout (so that ``--json``
output stays clean), no optional framework probes. Importing Taichi does not initialise it;
``engine.runtime.ensure`` does, once, in the thread that runs the kernels."""
import contextlib
import os

os.environ.setdefault("TI_SKIP_VERSION_CHECK", "ON")  # ti.init would otherwise go online
os.environ.setdefault("ENABLE_TAICHI_HEADER_PRINT", "false")
os.environ.setdefault("TI_ENABLE_TORCH", "0")
os.environ.setdefault("TI_ENABLE_PADDLE", "0")
os.environ.setdefault("TI_ENABLE_PYBUF", "0")
if not os.environ.get("HOME"):  # Taichi's import aborts the whole process without one (a C++ throw)
    import pwd
    import tempfile

    try:
        os.environ["HOME"] = pwd.getpwuid(os.getuid()).pw_dir or tempfile.gettempdir()
    except KeyError:  # (a user id without a password entry)
        os.environ["HOME"] = tempfile.gettempdir()


@contextlib.contextmanager
def quiet_stdout():
    """Discard what Taichi prints on stdout inside the block."""
    with open(os.devnull, "w") as sink, contextlib.redirect_stdout(sink):
        yield


@contextlib.contextmanager
def own_warnings_ignored(*packages: str):
    """Ignore, inside the block, the warnings that ``packages``' own modules raise (Taichi 1.7's
    import calls the deprecated locale.getdefaultlocale): a user's warning filters, even
    PYTHONWARNINGS=error, then do not break a third party's import; warnings of this package
    and of the user's code are untouched."""
    import warnings

    with warnings.catch_warnings():
        for package in packages:
            warnings.filterwarnings("ignore", module=rf"{package}(\.|$)")
        yield


with quiet_stdout(), own_warnings_ignored("taichi"):
    import taichi as ti  # noqa: E402


def _brief_source_positions() -> bool:
    """Make Taichi's front end note a node's position as one short line.

    Before it builds each AST node of a kernel, Taichi 1.7 formats the node's source position as
    a message with the source lines and a caret line wrapped by ``textwrap`` (only ever shown if
    compiling that node fails): measured, half of the front end's time (2.2 of 4.4 s for the
    fig06a kernel). The brief form keeps the file, line and function; inside an exception
    handler (Taichi's error path) the full message is formatted as before. Returns whether the
    patch applied (Taichi's internals as of 1.7; another layout is left alone)."""
    import sys

    try:
        from taichi.lang.ast.ast_transformer_utils import ASTTransformerContext
    except ImportError:  # pragma: no cover - another Taichi layout
        return False
    full = getattr(ASTTransformerContext, "get_pos_info", None)
    if full is None or getattr(full, "_nonschw_brief", False):
        return full is not None

    def get_pos_info(self, node):
        if sys.exc_info()[0] is not None:
            return full(self, node)
        return f'File "{self.file}", line {node.lineno + self.lineno_offset}, in {self.func.func.__name__}:\n'

    get_pos_info._nonschw_brief = True
    ASTTransformerContext.get_pos_info = get_pos_info
    return True


BRIEF_POSITIONS = _brief_source_positions()


def _remembered_sources() -> bool:
    """Make Taichi's front end look a function's source up once per process.

    Taichi 1.7 inlines a ``ti.func`` at every call site and looks its source up again each time
    (``inspect``: the module search and the tokenizer), 0.4 of 2.3 s of a profiled warm build of
    the fig06a kernel. The lookups are remembered per code object (a function defined anew, e.g.
    in a notebook cell, has a new one), and the same lines are returned. Returns whether the
    patch applied (Taichi's internals as of 1.7; another layout is left alone)."""
    try:
        from taichi.lang import kernel_impl
    except ImportError:  # pragma: no cover - another Taichi layout
        return False
    lines, file = getattr(kernel_impl, "getsourcelines", None), getattr(kernel_impl, "getsourcefile", None)
    if lines is None or file is None:
        return False
    if getattr(lines, "_nonschw_remembered", False):
        return True

    def remembered(lookup, fresh=lambda value: value):
        seen: dict = {}

        def by_code(obj):
            code = getattr(obj, "__code__", None)
            if code is None:
                return lookup(obj)
            if code not in seen:
                seen[code] = lookup(obj)
            return fresh(seen[code])
        return by_code

    getsourcelines = remembered(lines, lambda found: (list(found[0]), found[1]))
    getsourcefile = remembered(file)
    getsourcelines._nonschw_remembered = True
    kernel_impl.getsourcelines, kernel_impl.getsourcefile = getsourcelines, getsourcefile
    return True


REMEMBERED_SOURCES = _remembered_sources()

#: Taichi's version as "major.minor.patch".
TAICHI_VERSION = ".".join(map(str, ti.__version__))

__all__ = ["ti", "own_warnings_ignored", "quiet_stdout", "TAICHI_VERSION"]
