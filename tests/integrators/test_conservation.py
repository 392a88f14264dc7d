"""Conservation of the constraint H = -1/2 (Delta J = |H + 1/2|) by S2 and S4."""
import numpy as np
import pytest

from nonschw_ti import integrate

from conftest import FIG1


@pytest.mark.slow
@pytest.mark.parametrize("scheme,quoted_max", [("S4", 2.00e-7), ("S2", 5.48e-5)])
def test_dJ_bounded_to_w_1e6_at_sigma_4(scheme, quoted_max):
    # Fig. 1's orbit r0 = 15. Quoted maxima over every step to w = 1e6: ../shared/REFERENCE_VALUES.md
    # (independent C implementation).
    res = integrate(FIG1, r0=15.0, scheme=scheme, step=4.0, until=1e6, samples=4000)
    assert res.status[0] == 0 and res.w[0] == 1e6
    assert res.max_dJ[0] == pytest.approx(quoted_max, rel=0.02)
    dj = res.history["dJ"][0, : res.history_count[0]]
    quarter = dj.size // 4
    first, last = dj[1:quarter].max(), dj[-quarter:].max()
    # no secular growth: the envelope of the last quarter is that of the first
    assert last < 1.5 * first, (first, last)
    # and the error is not trending: a straight-line fit over the run explains almost nothing
    w = res.history["w"][0, : dj.size]
    slope = np.polyfit(w[1:], dj[1:], 1)[0]
    assert abs(slope) * 1e6 < 0.2 * res.max_dJ[0]


def test_s4_three_orders_below_s2_at_sigma_1():
    # Quoted (REFERENCE_VALUES.md) maxima over every step to w = 1e5: S2 3.42e-6 (final 1.43e-6),
    # S4 7.93e-10.
    res = integrate([FIG1, FIG1], r0=15.0, scheme="S2", step=1.0, until=1e5)
    s2_max, s2_final = res.max_dJ[0], res.final_dJ[0]
    s4 = integrate(FIG1, r0=15.0, scheme="S4", step=1.0, until=1e5)
    assert s2_max == pytest.approx(3.42e-6, rel=0.01)
    assert s2_final == pytest.approx(1.43e-6, rel=0.01)
    assert s4.max_dJ[0] == pytest.approx(7.93e-10, rel=0.01)
    ratio = np.log10(s2_max / s4.max_dJ[0])
    assert 3.0 <= ratio < 4.0, ratio


def test_state_after_1e4_steps_matches_independent_implementation():
    # REFERENCE_VALUES.md: r0 = 15, sigma = 1, after 1e4 steps: S4 r = 165.9535004086,
    # tau = 10011.1291376647; S2 r = 165.8369908434, tau = 10011.1292329533. Agreement is to
    # rounding accumulated over 1e4 steps (the two codes round their cube roots differently).
    for scheme, r_q, tau_q in (("S4", 165.9535004086, 10011.1291376647), ("S2", 165.8369908434, 10011.1292329533)):
        res = integrate(FIG1, r0=15.0, scheme=scheme, step=1.0, until=1e4)
        assert res.final("r")[0] == pytest.approx(r_q, rel=1e-10)
        assert res.final("tau")[0] == pytest.approx(tau_q, rel=1e-12)
