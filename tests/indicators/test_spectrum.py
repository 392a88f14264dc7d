"""The Lyapunov spectrum by QR of four deviation vectors: it sums to 0 for the symplectic map,
pairs as lambda_1 + lambda_4 = 0 with lambda_2, lambda_3 -> 0 on the chaotic Fig. 1 orbit, and
its lambda_1 is the tangent FLI's lambda; on the regular orbit lambda_1 falls with w."""
import numpy as np

from nonschw_ti import integrate

from conftest import FIG1


def _spectrum(r0s, until):
    res = integrate(FIG1, r0s, indicator="spectrum", step=4.0, until=until)
    assert (res.status == 0).all()
    return np.stack([res.outputs[f"lyapunov_{i}"] for i in range(1, 5)], axis=1)  # (orbits, 4)


def test_the_spectrum_sums_to_zero_and_pairs_on_the_chaotic_orbit():
    lam = _spectrum([15.0, 50.0], 2e6)
    assert np.all(np.abs(lam.sum(axis=1)) < 1e-9 * np.abs(lam[:, 0]))  # (measured: 8e-17 against 6e-5)
    regular, chaotic = lam
    assert chaotic[0] > 0 > chaotic[3] and abs(chaotic[0] + chaotic[3]) < 0.05 * chaotic[0]
    assert max(abs(chaotic[1]), abs(chaotic[2])) < 0.15 * chaotic[0]
    tangent = integrate(FIG1, 50.0, indicator="tangent", step=4.0, until=2e6).lyapunov[0]
    assert abs(chaotic[0] - tangent) < 0.1 * tangent
    assert regular[0] < 0.2 * chaotic[0]


def test_lambda_1_of_the_regular_orbit_falls_with_w():
    early, late = _spectrum([15.0], 2e5)[0], _spectrum([15.0], 2e6)[0]
    assert 0 < late[0] < early[0]
