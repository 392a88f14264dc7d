"""FLI (both methods), Lyapunov exponent, MEGNO and Poincare sections on cases with known answers."""
import math

import numpy as np
import pytest

from nonschw_ti import Status, integrate, propagate
from nonschw_ti.systems import deformed_schwarzschild as metric
from nonschw_ti import Section, classify, fast_lyapunov_indicator, poincare_section

from conftest import FIG1, log_w_slope

Q0 = FIG1.replace(Q=0.0)  # integrable: K = p_theta^2 + L^2/sin^2(theta) is conserved


@pytest.fixture(scope="module")
def fig1_fli():
    """Fig. 1's two orbits, S4, sigma = 4, to w = 2e6, with both FLI methods."""
    return {m: fast_lyapunov_indicator(FIG1, [15.0, 50.0], method=m, until=2e6, samples=200)
            for m in ("two-particle", "tangent")}


def test_fig1_orbits_are_classified_as_in_the_paper(fig1_fli):
    for method, res in fig1_fli.items():
        assert (res.status == Status.OK).all()
        assert list(classify(res.fli)) == ["regular", "chaotic"], (method, res.fli)
    assert np.array_equal(classify(fig1_fli["two-particle"].fli), classify(fig1_fli["tangent"].fli))


def test_fig1_fli_values_match_independent_implementation(fig1_fli):
    # ../shared/REFERENCE_VALUES.md (C implementation, two-particle, S4, sigma = 4): r0 = 15 gives
    # 2.5766 at w = 2e6 and -0.0823 at w = 1e6; r0 = 50 gives about 43 at w = 2e6 (chaotic: only
    # statistically comparable). With d0 = 1e-8 the regular orbit's separation is ~1e-8, so the
    # FLI there carries the rounding of two trajectories: our literal and fused products
    # (same map, different rounding) differ by 0.03, hence the 0.05 tolerance.
    tp = fig1_fli["two-particle"]
    assert tp.fli[0] == pytest.approx(2.5766, abs=0.05)
    h = tp.history
    i = int(np.flatnonzero(h["w"][0] == 1e6)[0])
    assert h["fli"][0, i] == pytest.approx(-0.0823, abs=0.05)
    # chaotic: realisations that differ by rounding give 42.6 .. 56.5 (measured), the C code 43
    assert 35.0 < tp.fli[1] < 60.0
    # tangent FLI of the regular orbit agrees with the two-particle one
    assert fig1_fli["tangent"].fli[0] == pytest.approx(tp.fli[0], abs=0.1)


def test_lyapunov_exponents(fig1_fli):
    tp, tg = fig1_fli["two-particle"], fig1_fli["tangent"]
    np.testing.assert_allclose(tp.lyapunov, math.log(10) * tp.fli / 2e6, rtol=1e-12)
    np.testing.assert_allclose(tg.lyapunov, math.log(10) * tg.fli / 2e6, rtol=1e-12)
    # the chaotic orbit's exponents agree between methods (finite-time estimates: 20%)
    assert tg.lyapunov[1] == pytest.approx(tp.lyapunov[1], rel=0.2)
    assert tg.lyapunov[1] > 10 * abs(tg.lyapunov[0])
    assert tp.megno is None and tg.megno[1] > 10


def test_tangent_run_follows_the_plain_orbit_bit_for_bit():
    plain = integrate(FIG1, r0=[15.0, 50.0], step=4.0, until=4e4)
    tan = integrate(FIG1, r0=[15.0, 50.0], step=4.0, until=4e4, indicator="tangent")
    np.testing.assert_array_equal(plain.state, tan.state)
    np.testing.assert_array_equal(plain.max_dJ, tan.max_dJ)


def test_two_particle_pull_back_and_accumulation():
    # the chaotic orbit separates past 0.1 many times; FLI keeps growing past log10(0.1/d0) = 7
    res = integrate(FIG1, r0=50.0, step=4.0, until=1e6, indicator="two-particle", samples=100)
    fli = res.history["fli"][0, : res.history_count[0]]
    assert fli.max() > 7 + 5
    # the neighbour is kept within 0.1 of the orbit
    from nonschw_ti.indicators.two_particle import PULL_BACK

    assert PULL_BACK == 0.1


def test_integrable_case_megno_tends_to_2_and_fli_grows_like_log_w():
    res = integrate(Q0, r0=[15.0, 30.0], theta0=1.4, step=4.0, until=2e7, indicator="tangent", samples=2000)
    assert (res.status == Status.OK).all()
    assert np.all(np.abs(res.megno - 2.0) < 0.25), res.megno
    h, m = res.history, res.history_count[0]
    for i in range(2):
        w, fli = h["w"][i, 1:m], h["fli"][i, 1:m]
        # deviations grow linearly: the envelope of the FLI rises by one unit per decade of w
        # (measured to w = 1e8: +1.08, +1.01 and +1.13, +1.00 per decade for these two orbits)
        decades = [fli[(w > 10**k) & (w <= 10 ** (k + 1))].max() for k in (5, 6)]
        assert 0.6 < decades[1] - decades[0] < 1.6, decades
        assert fli[-1] < 6.0 and log_w_slope(w[w > 1e5], fli[w > 1e5]) < 2.5
    # whereas a chaotic orbit's FLI grows linearly in w
    chaotic = integrate(FIG1, r0=50.0, step=4.0, until=2e6, indicator="tangent", samples=60)
    w, fli = chaotic.history["w"][0, 1:], chaotic.history["fli"][0, 1:]
    assert log_w_slope(w[w > 2e5], fli[w > 2e5]) > 20


def test_integrable_section_lies_on_the_analytic_curve():
    # Q = 0: at theta = pi/2 every crossing has p_theta^2 = K - L^2, so H(r, p_r, p_theta) = -1/2
    # with that p_theta is an analytic curve in (r, p_r).
    res = integrate(Q0, r0=[15.0, 30.0], theta0=1.4, step=0.5, until=2e5, section=Section(capacity=1000))
    for i in range(2):
        y0 = res.initial[i]
        K = y0[3] ** 2 + Q0.L**2 / math.sin(y0[1]) ** 2
        pts = res.section.points(i)
        assert pts["r"].size >= 10
        on_curve = np.stack([pts["r"], np.full_like(pts["r"], math.pi / 2), pts["p_r"],
                             np.full_like(pts["r"], math.sqrt(K - Q0.L**2))], axis=-1)
        assert np.max(np.abs(metric.hamiltonian(on_curve, Q0.as_row()) + 0.5)) <= 1e-8


def test_refined_crossings_lie_on_the_plane_at_the_orbit_dJ_level():
    res = poincare_section(FIG1, [15.0, 50.0], until=1e6, section=Section(capacity=10000))
    for i in range(2):
        pts = res.section.points(i)
        assert pts["r"].size > 100
        assert np.max(np.abs(pts["theta"] - math.pi / 2)) <= 1e-10
        assert np.all(pts["p_theta"] > 0)  # upward crossings
        assert np.max(pts["dJ"]) <= 1.5 * res.max_dJ[i] + 1e-15
        assert np.all(np.diff(pts["w"]) > 0) and pts["w"][-1] <= 1e6


def test_refined_crossing_is_a_point_of_the_orbit():
    # re-integrate from the last step before the crossing to the crossing time with a much finer
    # step: the same point, to the local error of one S4 step (about 1e-11 at sigma = 1)
    sig = 1.0
    res = integrate(FIG1, r0=15.0, step=sig, until=2e4, section=Section(capacity=100))
    pts = res.section.points(0)
    w_c = pts["w"][0]
    k = int(w_c // sig)
    y0 = res.initial
    before = propagate(y0, FIG1.as_row(), sig, k).state
    fine = propagate(before, FIG1.as_row(), (w_c - k * sig) / 400, 400).state[0]
    assert abs(fine[1] - math.pi / 2) < 1e-9
    assert fine[0] == pytest.approx(pts["r"][0], rel=1e-9)
    assert fine[2] == pytest.approx(pts["p_r"][0], abs=1e-9)


def test_downward_section_and_overflow_is_reported():
    big = poincare_section(FIG1, 50.0, until=5e5, section=Section(capacity=10000))
    small = poincare_section(FIG1, 50.0, until=5e5, section=Section(capacity=10))
    n = int(big.section.crossings[0])
    assert n > 10
    assert int(small.section.crossings[0]) == n and int(small.section.count[0]) == 10
    assert int(small.section.overflow[0]) == n - 10
    np.testing.assert_array_equal(small.section.data[0], big.section.data[0, :10])
    down = poincare_section(FIG1, 50.0, until=5e5, section=Section(direction=-1, capacity=10000))
    pts = down.section.points(0)
    assert pts["r"].size > 10 and np.all(pts["p_theta"] < 0)
    assert np.max(np.abs(pts["theta"] - math.pi / 2)) <= 1e-10


@pytest.mark.parametrize("method", ["two-particle", "tangent"])
def test_non_ok_orbits_have_nan_indicators(method):
    res = integrate(FIG1, r0=[15.0, 1000.0, 3.0], vary={"k3": [1.0, 1.0, 1.0]}, step=1.0, until=1e3,
                    indicator=method)
    assert [Status(s) for s in res.status] == [Status.OK, Status.FORBIDDEN, Status.CAPTURED]
    assert np.isfinite(res.fli[0]) and np.isnan(res.fli[1:]).all()
    assert np.isnan(res.lyapunov[1:]).all()
    if method == "tangent":
        assert np.isfinite(res.megno[0]) and np.isnan(res.megno[1:]).all()
    assert list(classify(res.fli)) == ["regular", "n/a", "n/a"]
