"""The Henon-Heiles system (Henon & Heiles, Astron. J. 69, 73 (1964)), the standard benchmark of
chaos indicators:

    H = (p_x^2 + p_y^2)/2 + (x^2 + y^2)/2 + x^2 y - y^3/3

split into its kinetic part T = (p_x^2 + p_y^2)/2 (a drift) and its potential V (a kick), each
solved exactly; state (x, y, p_x, p_y, t), one parameter: E, the energy the orbit keeps. Bounded
orbits need E < 1/6 (the saddle energy); E = 1/8 is the classic mixed phase space. The section
is x = 0 with p_x > 0 (``start_on_section`` solves p_x from E). The Taichi side is
``systems.henon_heiles.kernel``.
"""
from __future__ import annotations

import numpy as np

from ...system.contract import System
from ...system.status import Status

#: The energy of the saddle points: orbits below it are bounded.
ESCAPE_ENERGY = 1.0 / 6.0
#: How far a start may lie off its energy E (relative to max(1, |E|)) and still be accepted.
START_TOLERANCE = 1e-12


def potential(x, y):
    return 0.5 * (x * x + y * y) + x * x * y - y * y * y / 3.0


def hamiltonian(state, params):
    """H for states (..., >= 4) = (x, y, p_x, p_y, ...)."""
    s = np.asarray(state, dtype=np.float64)
    x, y, px, py = (s[..., i] for i in range(4))
    return 0.5 * (px * px + py * py) + potential(x, y)


def gradient(state, params):
    """dH/d(x, y, p_x, p_y), shape (..., 4)."""
    s = np.asarray(state, dtype=np.float64)
    x, y, px, py = (s[..., i] for i in range(4))
    return np.stack([x + 2.0 * x * y, y + x * x - y * y, px, py], axis=-1)


def energy(params) -> np.ndarray:
    return np.atleast_2d(np.asarray(params, dtype=np.float64))[:, 0]


def start_status(state, params) -> np.ndarray:
    """OK; NONFINITE for a non-finite number; FORBIDDEN for a state that is not on its energy E."""
    y, p = np.atleast_2d(state), np.atleast_2d(params)
    status = np.zeros(y.shape[0], np.int32)
    finite = np.isfinite(y[:, :4]).all(axis=1) & np.isfinite(p[:, 0])
    status[~finite] = Status.NONFINITE
    with np.errstate(all="ignore"):
        off = np.abs(hamiltonian(y, p) - p[:, 0]) > START_TOLERANCE * np.maximum(1.0, np.abs(p[:, 0]))
    status[finite & off] = Status.FORBIDDEN
    return status


def px_squared(y, py, E, x=0.0):
    """p_x^2 that puts (x, y, p_y) on the energy E."""
    return 2.0 * (E - potential(x, y)) - py * py


def start_on_section(y, py, E):
    """States on the section x = 0, p_x > 0 at energy E: (N, 5), and ok (N,) where p_x^2 >= 0."""
    y, py, E = np.broadcast_arrays(*(np.atleast_1d(np.asarray(a, dtype=np.float64)) for a in (y, py, E)))
    px2 = px_squared(y, py, E)
    ok = np.isfinite(px2) & (px2 >= 0.0)
    state = np.zeros((y.size, 5))
    state[:, 1], state[:, 3] = y, py
    state[:, 2] = np.where(ok, np.sqrt(np.where(ok, px2, 0.0)), np.nan)
    return state, ok


def neighbour_states(state, params, d0):
    """The two-particle FLI neighbours: x + d0, same y and p_y, p_x re-solved on the energy E
    with the sign of p_x. Returns (neighbour (N, 5), ok (N,) bool)."""
    state = np.atleast_2d(np.asarray(state, dtype=np.float64))
    nb = state.copy()
    nb[:, 0] += d0
    with np.errstate(invalid="ignore"):
        px2 = px_squared(nb[:, 1], nb[:, 3], energy(params), x=nb[:, 0])
    ok = np.isfinite(px2) & (px2 >= 0.0)
    sign = np.where(state[:, 2] < 0.0, -1.0, 1.0)
    nb[:, 2] = np.where(ok, sign * np.sqrt(np.where(ok, px2, 0.0)), np.nan)
    return nb, ok


def scan_start(params, y0, py0):
    """A scan's orbits: on the section x = 0 at (y0, p_y0) with p_x > 0 solved from E;
    FORBIDDEN where the energy does not reach the point, NONFINITE for a non-finite number."""
    params = np.atleast_2d(np.asarray(params, dtype=np.float64))
    state, ok = start_on_section(y0, py0, params[:, 0])
    status = np.where(ok, Status.OK, Status.FORBIDDEN).astype(np.int32)
    finite = np.isfinite(state[:, [1, 3]]).all(axis=1) & np.isfinite(params[:, 0])
    status[~finite] = Status.NONFINITE
    return state, status


QUANTITIES = {"E": ("energy H", "1"), "y0": ("initial y on the section x = 0", "1"),
              "py0": ("initial p_y on the section x = 0", "1"), "x": ("x", "1"), "y": ("y", "1"),
              "p_x": ("momentum p_x", "1"), "p_y": ("momentum p_y", "1"), "t": ("time", "1"),
              "tau": ("final time t", "1"), "dJ": ("|H - E|", "1"), "max_dj": ("largest |H - E|", "1"),
              "final_dj": ("final |H - E|", "1")}
LABELS = {"y0": "y0", "py0": "p_y0"}


def problem(values: dict) -> str | None:
    """Orbits escape above the saddle energy 1/6."""
    if not values["E"] < ESCAPE_ENERGY:
        return f"E = {values['E']!r} must be < 1/6 (the saddle energy; above it orbits escape)"
    return None


def fill_params(state, given: dict):
    """E as given, else H at the start."""
    return np.array([given["E"]]) if "E" in given else hamiltonian(state, None)[:, None]


SYSTEM = System(
    name="henon-heiles",
    summary="the Henon-Heiles potential, kinetic and potential parts (an external benchmark of the indicators)",
    citation="Henon & Heiles, Astron. J. 69, 73 (1964)",
    state_names=("x", "y", "p_x", "p_y", "t"), param_names=("E",), defaults=(0.125,),
    hamiltonian=hamiltonian, gradient=gradient, energy=energy, start_status=start_status,
    neighbour=neighbour_states, kernel="nonschw_ti.systems.henon_heiles.kernel:KERNEL", section_plane=0, section_at=0.0,
    fill_params=fill_params, default_step=0.05, default_span=1e4, start_names=("y0", "py0"), start=scan_start,
    quantities=QUANTITIES, labels=LABELS, problem=problem)
