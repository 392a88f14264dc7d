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


@pytest.mark.parametrize("indicator", [None, "two-particle", "tangent"])
def test_the_cuda_layout_runs_on_the_cpu_bit_for_bit(monkeypatch, indicator):
    # what --arch cuda compiles (one orbit per thread, lanes = 1, range(n) without the CPU's block
    # spreading), built and run on the CPU here, where no GPU is lent: the same bits as the CPU
    # layout at 8 lanes. It checks the kernel logic of the CUDA path, not the CUDA backend itself.
    from nonschw_ti.engine import driver

    y, p, st = fig6a_batch(20)
    cpu = propagate(y, p, SIGMA, 300, status=st, indicator=indicator, lanes=8)
    built = []
    real = driver.KernelConfig

    def cuda_layout(**kw):
        built.append(kw)
        return real(**{**kw, "spread": False})

    monkeypatch.setattr(driver, "KernelConfig", cuda_layout)
    flat = propagate(y, p, SIGMA, 300, status=st, indicator=indicator, lanes=1)
    assert built and built[-1]["lanes"] == 1
    np.testing.assert_array_equal(flat.status, cpu.status)
    np.testing.assert_array_equal(flat.state, cpu.state)
    for name, value in cpu.outputs.items():
        np.testing.assert_array_equal(flat.outputs[name], value, err_msg=name)
