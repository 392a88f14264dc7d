"""GALI_k (Skokos, Bountis & Antonopoulos 2007) of the Fig. 1 orbits: on the chaotic one the
volumes fall as the Lyapunov spectrum of the same vectors says, exp(-sum_{j<=k} (lambda_1 -
lambda_j) w); on the regular one GALI_2 stays bounded away from 0 while GALI_3 and GALI_4 fall as
powers of w; and the stop at GALI_2's threshold."""
import numpy as np
import pytest

from nonschw_ti import integrate
from nonschw_ti.indicators import REGISTRY

from conftest import FIG1

GALI = ("gali_2", "gali_3", "gali_4")


def _histories(res, names, orbit=0):
    m = int(res.history_count[orbit])
    return {name: res.history[name][orbit, 1:m] for name in ("w", *names)}


def test_chaotic_gali_falls_at_the_rates_of_the_spectrum_of_the_same_vectors():
    """The GALI vectors and the spectrum's start alike (the unit vectors of the coordinates) and
    are carried by the same Jacobians, so once they have aligned, ln GALI_k(w) = sum_{j<=k}
    (lambda_j(w) - lambda_1(w)) w + a constant (the logarithms of the vectors' norms relative to
    exp(lambda_1 w)); both as histories of the chaotic orbit (r0 = 50), from w = 1.2e5 (the orbit
    leaves its sticky start near 1e5) while GALI_k is above the rounding floor."""
    gali = _histories(integrate(FIG1, 50.0, indicator="gali", step=4.0, until=3e5, samples=30), GALI)
    spec = _histories(integrate(FIG1, 50.0, indicator="spectrum", step=4.0, until=3e5, samples=30),
                      [f"lyapunov_{i}" for i in range(1, 5)])
    np.testing.assert_array_equal(gali["w"], spec["w"])
    lam = np.stack([spec[f"lyapunov_{i}"] for i in range(1, 5)], axis=1)
    w = gali["w"]
    for k, name, floor in zip((2, 3, 4), GALI, (1e-12, 1e-22, 1e-28)):
        predicted = np.sum(lam[:, :k] - lam[:, :1], axis=1) * w  # (<= 0)
        offset = np.log(gali[name]) - predicted
        use = (w >= 1.2e5) & (gali[name] > floor)
        assert use.sum() >= 4 and np.ptp(predicted[use]) > 10.0, name  # (a real range of rates)
        assert np.ptp(offset[use]) < 1.0, name  # (measured: 0.3 or less)
    final = integrate(FIG1, 50.0, indicator="gali", step=4.0, until=2e6).outputs
    assert all(final[name][0] < 1e-12 for name in GALI)


def test_regular_gali_2_stays_bounded_while_gali_3_and_gali_4_fall_as_powers_of_w():
    """r0 = 15 (regular): the medians of log GALI_k over log-spaced windows of w. GALI_2's stay
    level; GALI_3's and GALI_4's fall on straight lines in log-log (slopes about -1 and -2,
    GALI_4's twice GALI_3's), far above what an exponential decay would leave."""
    h = _histories(integrate(FIG1, 15.0, indicator="gali", step=4.0, until=4e6, samples=400), GALI)
    w = h["w"]
    edges = np.logspace(5, np.log10(4e6), 6)
    mid = np.log10(np.sqrt(edges[:-1] * edges[1:]))
    med = {name: np.array([np.median(np.log10(h[name][(w >= a) & (w < b)])) for a, b in zip(edges[:-1], edges[1:])])
           for name in GALI}
    slope = {name: np.polyfit(mid, med[name], 1)[0] for name in GALI}
    assert abs(slope["gali_2"]) < 0.2 and med["gali_2"].min() > -3.0
    assert -1.6 < slope["gali_3"] < -0.4 and -3.2 < slope["gali_4"] < -0.8
    assert 1.4 < slope["gali_4"] / slope["gali_3"] < 2.6
    assert med["gali_4"][-1] > -20.0  # (the chaotic orbit's GALI_4 is below 1e-40 by w = 4e5)
    reads = REGISTRY["gali"].reads
    assert reads.name == "gali_2" and reads.read(10.0 ** med["gali_2"]).tolist() == ["regular"] * 5


@pytest.mark.parametrize("method", ["gali", "sali"])
def test_stop_at_ends_each_orbit_once_its_reading_falls_below_the_threshold(method):
    """stop_at ends the chaotic orbit at the first step its reading is <= the threshold (SALI,
    GALI_2: chaotic below it) and leaves the regular one running to the end."""
    full = integrate(FIG1, [15.0, 50.0], indicator=method, step=4.0, until=4e5, samples=100_000)  # (a row a step)
    stopped = integrate(FIG1, [15.0, 50.0], indicator=method, step=4.0, until=4e5, stop_at=1e-8)
    name = REGISTRY[method].reads.name
    alone = integrate(FIG1, [15.0, 50.0], indicator=method, step=4.0, until=4e5)  # (GALI: volumes at the end only)
    assert all(np.array_equal(alone.outputs[k], full.outputs[k]) for k in full.outputs)
    curve = full.history[name][1, 1:full.history_count[1]]
    assert stopped.steps[0] == full.steps[0] == 100_000
    assert stopped.outputs[name][1] <= 1e-8 < stopped.outputs[name][0]
    assert 0 < stopped.steps[1] < 100_000
    assert stopped.steps[1] == int(np.argmax(curve <= 1e-8)) + 1  # (row j + 1 is step j + 1)
    assert stopped.outputs[name][1] == curve[stopped.steps[1] - 1]
