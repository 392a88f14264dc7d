"""The Sundman-type transformation d tau = (1 + h) r^alpha dw: every scheme x alpha."""
import math

import numpy as np
import pytest

from nonschw_ti import SCHEMES, Status, integrate, propagate
from nonschw_ti.systems import deformed_schwarzschild as metric
from nonschw_ti.engine import runtime
from nonschw_ti import Section, classify, fast_lyapunov_indicator

from conftest import FIG1, rel_err
from test_tangent import OMEGA, _points

ALPHAS = (0.0, 1.0, 1.5)
LADDERS = {2: [2.0, 1.0, 0.5, 0.25], 4: [4.0, 2.0, 1.0, 0.5], 6: [8.0, 6.0, 4.0, 3.0], 8: [12.0, 10.0, 8.0, 6.0]}
SCALE = 15.0  # r at the periapsis of Fig. 1's orbit r0 = 15: steps in w scale as 15^-alpha


def _probe(name, alpha, states, vecs, params, s, with_tangent):
    from probes import probe_kernel

    runtime.ensure("cpu", runtime.describe()["threads"])
    y = np.ascontiguousarray(states, dtype=np.float64).copy()
    v = np.ascontiguousarray(vecs, dtype=np.float64).copy()
    p = np.ascontiguousarray(np.broadcast_to(params, (y.shape[0], 7)))
    probe_kernel(name, alpha=alpha)(y, v, p, float(s), int(with_tangent))
    return y, v


@pytest.mark.parametrize("alpha", [0.0, 1.0, 1.5, 0.7, 2.0])
@pytest.mark.parametrize("name", ["A", "B", "C", "D", "E", "F", "G", "DG"])
def test_alpha_flow_jacobians_equal_finite_differences(name, alpha):
    # alpha = 2 makes B's r^alpha p_r^2/2 the logarithmic case; 0.7 takes the pow() path
    for y, p in _points():
        s = 0.7 / SCALE**alpha
        ys = np.tile(y, (4, 1))
        y_out, m = _probe(name, alpha, ys, np.eye(4), p, s, True)
        y_plain, _ = _probe(name, alpha, y[None], np.zeros((1, 4)), p, s, False)
        np.testing.assert_array_equal(y_out[0], y_plain[0])
        m = m.T
        scales = np.maximum(np.abs(y[:4]), 1e-1)
        h = 1e-6
        fd = np.empty((4, 4))
        for i in range(4):
            z = np.tile(y, (2, 1))
            z[0, i] += h * scales[i]
            z[1, i] -= h * scales[i]
            out, _ = _probe(name, alpha, z, np.zeros((2, 4)), p, s, False)
            fd[:, i] = (out[0, :4] - out[1, :4]) / (2 * h * scales[i])
        assert np.max(np.abs(m - fd)) <= 1e-6 * max(1.0, np.abs(m).max()), (name, alpha, m, fd)
        assert np.max(np.abs(m.T @ OMEGA @ m - OMEGA)) < 1e-9  # each exact flow is symplectic


def test_alpha_zero_path_reproduces_the_paper_scheme():
    p = FIG1.as_row()
    y0, _ = metric.initial_states(np.tile(p, (2, 1)), [15.0, 50.0])
    for scheme in ("S2", "S4"):
        for fused in (False, True):
            paper = propagate(y0, p, 1.0, 1000, scheme=scheme, fused=fused)
            generic = propagate(y0, p, 1.0, 1000, scheme=scheme, fused=fused, alpha=0.0, alpha_path=True)
            assert rel_err(paper.state, generic.state).max() <= 1e-12
            np.testing.assert_allclose(paper.state[:, 4], generic.state[:, 4], rtol=1e-12)


@pytest.fixture(scope="module", params=ALPHAS, ids=lambda a: f"alpha{a:g}")
def alpha_reference(request):
    a = request.param
    span = 240.0 / SCALE**a
    p = FIG1.as_row()
    y0, _ = metric.initial_states(p[None], 15.0)
    ref = propagate(y0, p, 0.01 / SCALE**a, int(round(span / (0.01 / SCALE**a))), scheme="S8-KahanLi", alpha=a)
    return a, span, y0, ref.state[0]


@pytest.mark.parametrize("name", list(SCHEMES))
def test_order_for_every_scheme_and_alpha(name, alpha_reference):
    a, span, y0, ref = alpha_reference
    scheme = SCHEMES[name]
    ladder = np.array(LADDERS[scheme.order]) / SCALE**a
    res = propagate(np.repeat(y0, ladder.size, axis=0), FIG1.as_row(), ladder,
                    np.round(span / ladder).astype(np.int64), scheme=scheme, alpha=a)
    assert (res.status == 0).all()
    err = np.max(np.abs(res.state[:, :4] - ref[:4]) / np.maximum(np.abs(ref[:4]), 1.0), axis=1)
    assert err.min() > 1e-11, err
    slope = np.polyfit(np.log(ladder), np.log(err), 1)[0]
    assert abs(slope - scheme.order) <= 0.3, (name, a, slope, err)


@pytest.mark.slow
@pytest.mark.parametrize("alpha", ALPHAS)
@pytest.mark.parametrize("name", list(SCHEMES))
def test_conservation_is_bounded_for_every_scheme_and_alpha(name, alpha):
    step = {0.0: 4.0, 1.0: 0.4, 1.5: 0.04}[alpha] * (2.0 if SCHEMES[name].order >= 6 else 1.0)
    res = integrate(FIG1, r0=15.0, scheme=name, step=step, until_tau=1e6, alpha=alpha, samples=400)
    assert res.status[0] == 0 and res.state[0, 4] >= 1e6
    dj = res.history["dJ"][0, 1:res.history_count[0]]
    quarter = dj.size // 4
    assert dj[-quarter:].max() < 2.0 * dj[:quarter].max() + 1e-15, (dj[:quarter].max(), dj[-quarter:].max())
    assert res.max_dJ[0] < (1e-3 if SCHEMES[name].order == 2 else 1e-5)


def test_until_tau_stops_every_orbit_at_its_proper_time():
    res = integrate(FIG1, r0=[15.0, 50.0, 1000.0], step=0.04, until_tau=2e5, alpha=1.5, samples=50)
    assert [Status(s) for s in res.status] == [Status.OK, Status.OK, Status.FORBIDDEN]
    tau = res.state[:2, 4]
    r = res.state[:2, 0]
    one_step = 0.04 * (1.0 + metric.h(r, *FIG1.as_row()[3:])) * r**1.5 * 1.5  # d tau of a step, with margin
    assert np.all(tau >= 2e5) and np.all(tau - 2e5 < one_step), (tau, one_step)
    # the samples come at every 2e5/50 of proper time, ending at the last step
    m = res.history_count[0]
    t = res.history["tau"][0, :m]
    assert m >= 50 and np.all(np.diff(t) > 0) and t[-1] == tau[0]
    # the paper's alpha = 0 with until_tau: w ~ tau
    paper = integrate(FIG1, r0=15.0, step=4.0, until_tau=1e4)
    assert abs(paper.state[0, 4] - 1e4) < 5.0


def test_alpha_three_halves_section_lies_on_the_integrable_curve():
    q0 = FIG1.replace(Q=0.0)
    res = integrate(q0, r0=[15.0, 30.0], theta0=1.4, step=0.02, until_tau=2e5, alpha=1.5, section=Section(capacity=500))
    for i in range(2):
        y0 = res.initial[i]
        K = y0[3] ** 2 + q0.L**2 / math.sin(y0[1]) ** 2
        pts = res.section.points(i)
        assert pts["r"].size >= 10
        assert np.max(np.abs(pts["theta"] - math.pi / 2)) <= 1e-10
        curve = np.stack([pts["r"], np.full_like(pts["r"], math.pi / 2), pts["p_r"],
                          np.full_like(pts["r"], math.sqrt(K - q0.L**2))], axis=-1)
        assert np.max(np.abs(metric.hamiltonian(curve, q0.as_row()) + 0.5)) <= 1e-8


@pytest.mark.parametrize("method", ["two-particle", "tangent"])
def test_fig1_classification_kept_at_alpha_three_halves(method):
    res = fast_lyapunov_indicator(FIG1, [15.0, 50.0], method=method, until=None, until_tau=2e6, step=0.04,
                                  alpha=1.5)
    assert list(classify(res.fli)) == ["regular", "chaotic"], res.fli
    assert np.all(res.state[:, 4] >= 2e6)
    # and it is much cheaper than the paper's sigma = 4 (steps per unit proper time)
    assert res.steps.max() < 2e6 / 4.0 / 4.0
