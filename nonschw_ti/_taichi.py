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


@contextlib.contextmanager
def quiet_stdout():
    """Discard what Taichi prints on stdout inside the block."""
    with open(os.devnull, "w") as sink, contextlib.redirect_stdout(sink):
        yield


with quiet_stdout():
    import taichi as ti  # noqa: E402

#: Taichi's version as "major.minor.patch".
TAICHI_VERSION = ".".join(map(str, ti.__version__))

__all__ = ["ti", "quiet_stdout", "TAICHI_VERSION"]
