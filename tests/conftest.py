"""Shared fixtures: Taichi initialised once per session (CPU, float64, fast_math off)."""
import os

import numpy as np
import pytest

os.environ.setdefault("TI_SKIP_VERSION_CHECK", "ON")

from nonschw_ti import Params, runtime  # noqa: E402

#: Fig. 1 of Zhang et al. (2022): E = 0.9965, L = 4, Q = 6e-4, k0 = 1e-3, k1 = 1e-2, k2 = 0.1, k3 = 1.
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
