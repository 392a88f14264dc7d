"""Shared fixtures: Taichi initialised once per session (CPU, float64, fast_math off), the
parameter sets of the paper's figures, and small helpers the test modules share."""
import json
import os

import numpy as np
import pytest

os.environ.setdefault("TI_SKIP_VERSION_CHECK", "ON")
# One orbit per thread unless a test asks for lanes (W = 4 kernels take about twice as long to
# compile, and this suite compiles hundreds): tests/engine/test_lanes.py checks, variant by
# variant, that W = 2, 4 and 8 give the bits of W = 1, so the physics checked here at W = 1 holds
# at every lane count. Subprocesses (the command-line tests) inherit the setting.
os.environ.setdefault("NONSCHW_TI_LANES", "1")

from nonschw_ti import Params  # noqa: E402
from nonschw_ti.systems import deformed_schwarzschild as metric  # noqa: E402
from nonschw_ti.engine import runtime  # noqa: E402
from nonschw_ti.products.recording import read_recording  # noqa: E402

#: Fig. 1 of Zhang et al. (2021): E = 0.9965, L = 4, Q = 6e-4, k0 = 1e-3, k1 = 1e-2, k2 = 0.1, k3 = 1.
FIG1 = Params()
#: Fig. 6a base point (Q is scanned there): E = 0.9915, L = 4, Q = 8e-4, k0 = 1e-4.
FIG6A = Params(E=0.9915, L=4.0, Q=8e-4, k0=1e-4, k1=1e-2, k2=0.1, k3=1.0)
#: A Fig. 10-14 style point with larger deformation.
FIG12 = Params(E=0.995, L=4.6, Q=8e-4, k0=5e-4, k1=5e-3, k2=0.5, k3=1.0)


@pytest.fixture(scope="session", autouse=True)
def taichi_cpu():
    """Initialise Taichi once: CPU, float64, fast_math=False, all cores."""
    return runtime.ensure("cpu", runtime.default_threads())


def rel_err(a, b):
    """max |a - b| / max |a| per orbit over (r, theta, p_r, p_theta)."""
    a = np.asarray(a)[..., :4]
    b = np.asarray(b)[..., :4]
    return np.max(np.abs(a - b), axis=-1) / np.max(np.abs(a), axis=-1)


#: The step of the Fig. 6a batch (the paper's sigma = 4).
SIGMA6A = 4.0


def fig6a_batch(n: int):
    """n orbits of Fig. 6a, r0 = 70, Q spread over [5e-4, 1.2e-3]: (state, params, status)."""
    q = 5e-4 + 7e-4 * np.arange(n) / max(n - 1, 1)
    params = np.tile(FIG6A.as_row(), (n, 1))
    params[:, 2] = q
    state, status = metric.initial_states(params, 70.0)
    return state, params, status


def log_w_slope(w: np.ndarray, fli: np.ndarray) -> float:
    """Least-squares slope of FLI against log10 w (about 1 for a regular orbit's linear
    growth of deviations, unbounded for a chaotic one)."""
    keep = (w > 0) & np.isfinite(fli)
    return float(np.polyfit(np.log10(w[keep]), fli[keep], 1)[0]) if keep.sum() >= 2 else float("nan")


def recording_fingerprint(path) -> str:
    """A stable JSON dump of what an .rrd holds (to compare two recordings)."""
    return json.dumps(read_recording(path), sort_keys=True, default=str)


def snapshot(path):
    """A file's bytes, or a folder's files (relative names) and their bytes: to show a product
    or a Zarr store untouched."""
    import pathlib

    path = pathlib.Path(path)
    if path.is_dir():
        return sorted((str(p.relative_to(path)), p.read_bytes()) for p in path.rglob("*") if p.is_file())
    return path.read_bytes()


def params_toml(params: Params = FIG1, **starts: float) -> str:
    """The [params] table of a spec: E, L, Q, k0..k3 of ``params`` and the starts given (r0, pr0)."""
    values = {**{name: getattr(params, name) for name in metric.PARAM_NAMES}, **starts}
    return "[params]\n" + "".join(f"{k} = {v!r}\n" for k, v in values.items())


#: A scan spec over Fig. 6a's orbits (two-particle FLI against Q at r0 = 70, E = 0.9915, L = 4),
#: shared by the spec, journal and Dask tests; ``fig6a_spec`` fills in the blanks.
FIG6A_SPEC = """
name = "{name}"
description = "Fig. 6a orbits, for the tests"
{params}[integrator]
scheme = "S4"
step = 4.0
until = {until}
[indicator]
kind = "fli"
method = "two-particle"
d0 = 1e-8
threshold = 6.0
[[axes]]
name = "Q"
start = 5e-4
stop = 1.2e-3
num = {num}
[presets.quick]
until = {quick_until}
{quick_num}"""


def fig6a_spec(until, *, name: str = "resume_test", num: int = 24, quick_until="2e4", quick_num: str = "") -> str:
    """The TOML text of ``FIG6A_SPEC`` with these values."""
    return FIG6A_SPEC.format(name=name, until=until, num=num, quick_until=quick_until, quick_num=quick_num,
                             params=params_toml(FIG6A, r0=70.0))


#: A 16 x 16 (Q, k0) map refined from 4 x 4 in 2 levels; tau = 1e3 and threshold 0.5 leave a
#: ragged edge, so each level has several tiles of TILE orbits (2, 4 and 10) and runs in well under a second.
SMALL_MAP_SPEC = """
name = "{name}"
description = "refined completeness test map"
[params]
E = 0.9915
L = 4.0
Q = 0.0008
k0 = 0.0001
k1 = 0.01
k2 = 0.1
k3 = 1.0
r0 = 70.0
[integrator]
scheme = "S4"
step = 0.04
alpha = 1.5
until_tau = 1e3
[indicator]
kind = "fli"
method = "two-particle"
d0 = 1e-8
threshold = 0.5
[[axes]]
name = "Q"
start = 0.0004
stop = 0.0014
num = 16
[[axes]]
name = "k0"
start = -0.01
stop = 0.008
num = 16
{refine}
"""
