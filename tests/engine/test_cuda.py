"""The CUDA backend runs the same kernels (skipped cleanly where no CUDA device exists)."""
import numpy as np
import pytest

from nonschw_ti import NonschwError, propagate
from nonschw_ti.engine import runtime
from conftest import SIGMA6A as SIGMA, fig6a_batch


def _has_cuda() -> bool:
    try:
        runtime.ensure("cuda")
        return True
    except NonschwError:
        return False
    finally:
        runtime.ensure("cpu", runtime.default_threads())


HAS_CUDA = _has_cuda()


def test_missing_cuda_is_reported_not_silently_replaced_by_the_cpu():
    if HAS_CUDA:
        pytest.skip("this machine has a CUDA device")
    with pytest.raises(NonschwError, match="arch 'cuda' is not available on this machine"):
        propagate(np.zeros((1, 5)) + [15.0, 1.5, 0.0, 4.0, 0.0], np.ones(7), 1.0, 1, arch="cuda")
    assert runtime.describe()["arch"] is None or runtime.describe()["arch"] == "cpu"


@pytest.mark.skipif(not HAS_CUDA, reason="no CUDA device on this machine")
@pytest.mark.parametrize("indicator", [None, "two-particle", "tangent"])
def test_cuda_kernel_agrees_with_the_cpu(indicator):
    y, p, st = fig6a_batch(64)
    cpu = propagate(y, p, SIGMA, 250, arch="cpu", status=st, indicator=indicator)
    gpu = propagate(y, p, SIGMA, 250, arch="cuda", status=st, indicator=indicator)
    runtime.ensure("cpu", runtime.default_threads())
    np.testing.assert_array_equal(gpu.status, cpu.status)
    assert np.max(np.abs(gpu.state - cpu.state) / np.maximum(np.abs(cpu.state), 1e-300)) <= 1e-10
    if indicator:
        assert np.max(np.abs(gpu.fli - cpu.fli)) <= 1e-6
