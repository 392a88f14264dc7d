"""The tangent map: each sub-flow's Jacobian against central finite differences, and the
symplecticity of the tangent map of a whole S4 step."""
import numpy as np
import pytest

from nonschw_ti import SCHEMES, propagate
from nonschw_ti.systems import deformed_schwarzschild as metric
from nonschw_ti.engine import runtime
from nonschw_ti.indicators.tangent_map import tangent_start

from conftest import FIG1, FIG12

OMEGA = np.block([[np.zeros((2, 2)), np.eye(2)], [-np.eye(2), np.zeros((2, 2))]])


def _probe(name, states, vecs, params, s, with_tangent, scheme=None, fused=False):
    from probes import probe_kernel

    runtime.ensure("cpu", runtime.describe()["threads"])
    y = np.ascontiguousarray(states, dtype=np.float64).copy()
    v = np.ascontiguousarray(vecs, dtype=np.float64).copy()
    p = np.ascontiguousarray(np.broadcast_to(params, (y.shape[0], 7)))
    probe_kernel(name, SCHEMES[scheme] if scheme else None, fused)(y, v, p, float(s), int(with_tangent))
    return y, v


def _points():
    """Generic phase-space points (p_r != 0, theta off the plane) for two parameter sets."""
    out = []
    for params, r0 in ((FIG1, 15.0), (FIG1, 50.0), (FIG12, 20.0)):
        p = params.as_row()
        y0, _ = metric.initial_states(p[None], r0)
        out.append((propagate(y0, p, 1.0, 53).state[0], p))
    return out


def _fd_jacobian(name, y, p, s, scheme=None, fused=False, h=1e-6):
    scales = np.maximum(np.abs(y[:4]), 1e-1)
    batch = []
    for i in range(4):
        for sgn in (1.0, -1.0):
            z = y.copy()
            z[i] += sgn * h * scales[i]
            batch.append(z)
    out, _ = _probe(name, np.array(batch), np.zeros((8, 4)), p, s, False, scheme, fused)
    m = np.empty((4, 4))
    for i in range(4):
        m[:, i] = (out[2 * i, :4] - out[2 * i + 1, :4]) / (2 * h * scales[i])
    return m


def _tangent_jacobian(name, y, p, s, scheme=None, fused=False):
    ys = np.tile(y, (4, 1))
    y_out, m = _probe(name, ys, np.eye(4), p, s, True, scheme, fused)
    # the state moves exactly as without the tangent
    y_plain, _ = _probe(name, y[None], np.zeros((1, 4)), p, s, False, scheme, fused)
    np.testing.assert_array_equal(y_out[0], y_plain[0])
    return m.T  # column j = image of e_j


@pytest.mark.parametrize("name", ["A", "B", "C", "D", "E", "F", "G", "DG"])
def test_subflow_jacobian_equals_finite_differences(name):
    for y, p in _points():
        for s in (0.7, -2.0):
            exact = _tangent_jacobian(name, y, p, s)
            fd = _fd_jacobian(name, y, p, s)
            scale = max(1.0, np.abs(exact).max())
            assert np.max(np.abs(exact - fd)) <= 1e-6 * scale, (name, exact, fd)
            # and it is not the identity (the test can see a missing term)
            if name != "B" or abs(s) > 0:
                assert np.max(np.abs(exact - np.eye(4))) > 1e-9


@pytest.mark.parametrize("scheme", list(SCHEMES))
@pytest.mark.parametrize("fused", [False, True])
def test_step_tangent_map_is_symplectic_and_matches_differences(scheme, fused):
    for y, p in _points():
        m = _tangent_jacobian("step", y, p, 4.0, scheme, fused)
        assert np.max(np.abs(m.T @ OMEGA @ m - OMEGA)) < 1e-11
        fd = _fd_jacobian("step", y, p, 4.0, scheme, fused)
        assert np.max(np.abs(m - fd)) <= 1e-6 * max(1.0, np.abs(m).max())


def test_tangent_start_is_on_the_energy_surface():
    p = FIG1.as_row()
    y, _ = metric.initial_states(np.tile(p, (3, 1)), [15.0, 30.0, 50.0])
    v = tangent_start(y, p)
    grad = metric.hamiltonian_gradient(y, p)
    np.testing.assert_allclose(np.linalg.norm(v, axis=1), 1.0, rtol=1e-15)
    assert np.max(np.abs(np.sum(v * grad, axis=1))) < 1e-14
    # the gradient itself, against finite differences of H
    for i in range(4):
        e = np.zeros(5)
        e[i] = 1e-6
        fd = (metric.hamiltonian(y + e, p) - metric.hamiltonian(y - e, p)) / 2e-6
        np.testing.assert_allclose(grad[:, i], fd, rtol=1e-6, atol=1e-10)


@pytest.mark.parametrize("alpha", [None, 1.5])
@pytest.mark.parametrize("fused", [False, True])
def test_k_deviation_vectors_move_as_k_single_ones_bit_for_bit(alpha, fused):
    """One S4 step carrying K = 3 deviation vectors (one Jacobian per sub-flow for all of them)
    gives each vector, and the state, exactly what a step carrying that vector alone gives."""
    from probes import probe_kernel

    runtime.ensure("cpu", runtime.describe()["threads"])
    y, p = _points()[1]
    start = np.random.default_rng(7).standard_normal((1, 12))
    states, vecs = y[None].copy(), start.copy()
    probe_kernel("step", SCHEMES["S4"], fused, alpha, vectors=3)(states, vecs, p[None].copy(), 4.0, 1)
    assert not np.array_equal(vecs, start)
    for q in range(3):
        one_y, one_v = y[None].copy(), start[:, 4 * q:4 * q + 4].copy()
        probe_kernel("step", SCHEMES["S4"], fused, alpha)(one_y, one_v, p[None].copy(), 4.0, 1)
        np.testing.assert_array_equal(one_y, states)
        np.testing.assert_array_equal(one_v, vecs[:, 4 * q:4 * q + 4])
