"""SALI (Skokos 2001) of the Fig. 1 orbits: bounded away from 0 on the regular one, falling to
the rounding floor on the chaotic one, and the read of both."""
import numpy as np

from nonschw_ti import integrate
from nonschw_ti.indicators import REGISTRY
from nonschw_ti.indicators.sali import start
from nonschw_ti.systems.deformed_schwarzschild import hamiltonian_gradient, initial_states

from conftest import FIG1


def test_the_two_start_vectors_are_orthonormal_and_tangent_to_the_energy_surface():
    y, _ = initial_states(np.tile(FIG1.as_row(), (2, 1)), np.array([15.0, 50.0]))
    aux, ok = start(y, FIG1.as_row(), 1e-8)
    grad = hamiltonian_gradient(y, FIG1.as_row())
    v1, v2 = aux[:, :4], aux[:, 4:]
    assert ok.all()
    np.testing.assert_allclose(np.sum(v1 * v1, axis=1), 1.0, rtol=1e-14)
    np.testing.assert_allclose(np.sum(v2 * v2, axis=1), 1.0, rtol=1e-14)
    assert np.all(np.abs(np.sum(v1 * v2, axis=1)) < 1e-14)
    assert np.all(np.abs(np.sum(v1 * grad, axis=1)) < 1e-12 * np.linalg.norm(grad, axis=1))
    assert np.all(np.abs(np.sum(v2 * grad, axis=1)) < 1e-12 * np.linalg.norm(grad, axis=1))


def test_sali_stays_away_from_zero_on_the_regular_orbit_and_falls_on_the_chaotic_one():
    """Fig. 1: r0 = 15 is regular (its least SALI settles, far above 1e-8), r0 = 50 chaotic
    (SALI reaches the rounding floor, below 1e-12, well before w = 2e6)."""
    early = integrate(FIG1, [15.0, 50.0], indicator="sali", step=4.0, until=2e5).outputs["sali"]
    late = integrate(FIG1, [15.0, 50.0], indicator="sali", step=4.0, until=2e6).outputs["sali"]
    assert late[0] > 1e-6 and late[0] > 0.1 * early[0]
    assert late[1] < 1e-12 < early[0]
    reads = REGISTRY["sali"].outputs[0]
    assert list(reads.read(late)) == ["regular", "chaotic"]
