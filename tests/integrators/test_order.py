"""Convergence order of every registered scheme, and the printed-gamma FIX."""
import numpy as np
import pytest

from nonschw_ti import SCHEMES, Scheme, propagate
from nonschw_ti.systems import deformed_schwarzschild as metric

from conftest import FIG1

#: step ladders (sigma) in the asymptotic range of each order, well above the rounding floor
LADDERS = {2: [2.0, 1.0, 0.5, 0.25], 4: [4.0, 2.0, 1.0, 0.5], 6: [8.0, 6.0, 4.0, 3.0], 8: [12.0, 10.0, 8.0, 6.0]}
SPAN = 240.0


def _errors(scheme, ladder, w=1000.0):
    """|r(w) - r_ref(w)| on Fig. 1's orbit r0 = 15, reference S4 at sigma = 0.01."""
    p = FIG1.as_row()
    y, _ = metric.initial_states(np.tile(p, (len(ladder), 1)), 15.0)
    res = propagate(y, p, ladder, np.round(w / ladder).astype(np.int64), scheme=scheme)
    ref = propagate(y[:1], p, 0.01, int(round(w / 0.01)), scheme="S4")
    assert (res.status == 0).all() and ref.status[0] == 0
    return np.abs(res.state[:, 0] - ref.state[0, 0])


@pytest.fixture(scope="module")
def reference_state():
    """Fig. 1's orbit r0 = 15 at w = SPAN with the eighth-order scheme at sigma = 0.01 (its own
    error is below 1e-13 relative; the S6-KahanLi run at sigma = 0.02 agrees to 4e-13)."""
    p = FIG1.as_row()
    y0, _ = metric.initial_states(p[None], 15.0)
    return y0, propagate(y0, p, 0.01, int(SPAN / 0.01), scheme="S8-KahanLi").state[0]


@pytest.mark.parametrize("name", list(SCHEMES))
def test_every_registered_scheme_has_its_declared_order(name, reference_state):
    scheme = SCHEMES[name]
    y0, ref = reference_state
    ladder = np.array(LADDERS[scheme.order])
    res = propagate(np.repeat(y0, ladder.size, axis=0), FIG1.as_row(), ladder,
                    np.round(SPAN / ladder).astype(np.int64), scheme=scheme)
    assert (res.status == 0).all()
    err = np.max(np.abs(res.state[:, :4] - ref[:4]) / np.maximum(np.abs(ref[:4]), 1.0), axis=1)
    assert err.min() > 1e-11, err  # above the rounding floor of the reference
    slope = np.polyfit(np.log(ladder), np.log(err), 1)[0]
    assert abs(slope - scheme.order) <= 0.3, (slope, err)


def test_s4_errors_match_independent_implementation():
    # ../shared/REFERENCE_VALUES.md, S4 order check: r0 = 15, error of r at w = 1e3 against
    # sigma = 0.01, for sigma = 4, 2, 1, 0.5, 0.25. The last quoted value (2.69e-8) breaks the
    # 2^4 ratio of its neighbours (15.1); ours keeps it (16.0), hence the looser tolerance there.
    ladder = np.array([4.0, 2.0, 1.0, 0.5, 0.25])
    quoted = np.array([1.64e-3, 1.04e-4, 6.48e-6, 4.07e-7, 2.69e-8])
    err = _errors("S4", ladder)
    np.testing.assert_allclose(err[:4], quoted[:4], rtol=0.01)
    np.testing.assert_allclose(err[4], quoted[4], rtol=0.08)


def test_printed_gamma_is_not_fourth_order():
    # The paper prints gamma = 1/(1 - 2^(1/3)); with delta = 1 - 2 gamma that composition is
    # still symmetric and consistent, but only second order: the order test must see it.
    g = 1.0 / (1.0 - 2.0 ** (1.0 / 3.0))
    wrong = Scheme("S4-misprint", 4, (g, 1.0 - 2.0 * g, g), "misprint of Zhang et al. (2021)")
    ladder = np.array([0.5, 0.25, 0.125, 0.0625])
    err = _errors(wrong, ladder)
    slope = np.polyfit(np.log(ladder), np.log(err), 1)[0]
    assert abs(slope - 2.0) < 0.3, slope


def test_gamma_value():
    g = SCHEMES["S4"].stages[0]
    assert g == pytest.approx(1.3512071919596578, rel=1e-15)
    assert SCHEMES["S4"].stages[1] == pytest.approx(1 - 2 * g, rel=1e-15)
