"""The system contract (issue 26): the Henon-Heiles benchmark through the kernels and every
indicator, checked against its physics and its published behaviour, and a system defined in this
file alone running with every scheme."""
import dataclasses
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from nonschw_ti import api
from nonschw_ti.errors import NonschwError
from nonschw_ti.integrators.schemes import SCHEMES
from nonschw_ti.system import contract
from nonschw_ti.systems import henon_heiles as hh

from tangent_check import tangent_vs_differences

#: Test orbits of the Henon-Heiles system on its section x = 0 at E = 1/8: the chaotic start that
#: ChaosTools.jl and DynamicalSystems.jl use, and a regular one off the line p_y = 0 (there, by the
#: x -> -x symmetry, the first deviation vector e_x is tangent to the torus and does not grow, so
#: MEGNO tends to 0 rather than 2 and GALI decays more slowly: the "tangent vectors" case of
#: Skokos, Bountis & Antonopoulos 2007).
CHAOTIC = np.array([0.0, -0.25, 0.42081, 0.0, 0.0])
REGULAR = hh.start_on_section(0.3, 0.1, 0.125)[0][0]


def _on_energy(rows):
    state = np.array(rows, dtype=np.float64)
    return state, hh.hamiltonian(state, None)[:, None]


def _run(state, energy, step, n, **kw):
    return api.propagate(state, energy, step, n, system="henon-heiles", threads=1, **kw)


def _rhs(t, u):
    x, y, px, py = u
    return [px, py, -(x + 2 * x * y), -(y + x * x - y * y)]


def test_the_registry_knows_the_shipped_systems_and_refuses_unknown_ones():
    names = contract.systems()
    assert {"deformed-schwarzschild", "henon-heiles", "reissner-nordstrom"} <= set(names)
    assert contract.get_system().name == contract.DEFAULT == "deformed-schwarzschild"
    with pytest.raises(NonschwError, match="unknown system 'henon-heile'.*did you mean 'henon-heiles'"):
        contract.get_system("henon-heile")
    with pytest.raises(NonschwError, match="registered already"):
        contract.register(contract.dataclasses.replace(hh.SYSTEM, summary="another"))


def test_an_orbit_agrees_with_dop853_on_hamiltons_equations():
    state, energy = _on_energy([REGULAR, CHAOTIC])
    res = _run(state, energy, 0.01, 2000, scheme="S6-Yoshida")  # to t = 20
    assert np.all(res.status == 0) and res.state[:, 4] == pytest.approx(20.0, abs=1e-9)
    for k in range(2):
        ref = solve_ivp(_rhs, (0.0, 20.0), state[k, :4], method="DOP853", rtol=1e-13, atol=1e-13)
        assert np.max(np.abs(res.state[k, :4] - ref.y[:, -1])) < 1e-9


@pytest.mark.parametrize("name", list(SCHEMES))
def test_the_energy_error_falls_with_the_order_of_every_scheme(name):
    scheme = SCHEMES[name]
    state, energy = _on_energy([REGULAR])
    errors = []
    for step in ((0.4, 0.2) if scheme.order >= 6 else (0.2, 0.1)):  # (high orders: above the rounding floor)
        res = _run(state, energy, step, round(50.0 / step), scheme=name)
        errors.append(float(res.max_dJ[0]))
    slope = math.log2(errors[0] / errors[1])
    assert errors[1] < 1e-3 and slope == pytest.approx(scheme.order, abs=0.6), (errors, slope)


def test_the_tangent_map_is_the_derivative_of_the_step_map():
    """The tangent FLI of a unit deviation v is log10 |D Phi v| exactly; central differences of
    the flow map give the same to ~1e-7 (the shifted starts run at their own energies)."""
    state, _ = _on_energy([CHAOTIC])
    pairs = tangent_vs_differences(_run, state, lambda s: hh.hamiltonian(s, None)[:, None], 0.05, 400, seed=7)
    for tangent, differences in pairs:
        assert tangent == pytest.approx(differences, abs=1e-6)


def _slope(res, name, k, t_from=500.0):
    """d log GALI / d log t of orbit k's history after t_from (a least-squares fit)."""
    n = int(res.history_count[k])
    t, v = res.history["t"][k, :n], res.history[name][k, :n]  # (the system's clock)
    keep = t > t_from
    return float(np.polyfit(np.log10(t[keep]), np.log10(v[keep]), 1)[0])


def test_every_indicator_reads_the_standard_orbits_as_the_literature_does():
    state, energy = _on_energy([CHAOTIC, REGULAR])
    assert energy[:, 0] == pytest.approx(0.125, abs=1e-5)
    n = 20_000  # t = 1000 at step 0.05
    fli = _run(state, energy, 0.05, n, scheme="S4", indicator="tangent")
    two = _run(state, energy, 0.05, n, scheme="S4", indicator="two-particle")
    for r in (fli, two):  # FLI (Froeschle, Lega & Gonczi 1997): exponential growth against linear
        assert r.outputs["fli"][0] > 15 and 1.5 < r.outputs["fli"][1] < 4.5
    # MEGNO (Cincotta & Simo 2000): grows as lambda t / 2 for chaos, tends to 2 on a torus
    assert fli.outputs["megno"][0] > 10 and fli.outputs["megno"][1] == pytest.approx(2.0, abs=0.35)
    # SALI (Skokos 2001): -> 0 exponentially for chaos, stays finite for order
    sali = _run(state, energy, 0.05, n, scheme="S4", indicator="sali").outputs["sali"]
    assert sali[0] < 1e-8 and sali[1] > 1e-3
    # GALI_k (Skokos, Bountis & Antonopoulos 2007): all -> 0 exponentially for chaos; on a 2-torus
    # GALI_2 stays finite and GALI_k ~ t^-2(k - 2) for k = 3, 4 (fitted over t = 500..10^4)
    gali = _run(state, energy, 0.05, 10 * n, scheme="S4", indicator="gali", samples=400)
    assert all(gali.outputs[f"gali_{k}"][0] < 1e-12 for k in (2, 3, 4))
    assert [_slope(gali, f"gali_{k}", 1) for k in (2, 3, 4)] == pytest.approx([0.0, -2.0, -4.0], abs=0.15)
    # the spectrum of a Hamiltonian flow comes in pairs +-lambda (their sum is 0 to rounding)
    spec = _run(state, energy, 0.05, n, scheme="S4", indicator="spectrum").outputs
    lyap = np.stack([spec[f"lyapunov_{k}"] for k in range(1, 5)])
    assert np.all(np.abs(lyap.sum(axis=0)) < 1e-9)
    assert lyap[0, 0] == pytest.approx(fli.outputs["lyapunov"][0], rel=0.05) and abs(lyap[1, 0]) < 1e-2
    assert lyap[0, 1] < 0.15 * lyap[0, 0]  # (the regular orbit's: ~ ln(t)/t, towards 0)


def test_starts_off_their_energy_or_nonfinite_are_not_run():
    state, energy = _on_energy([CHAOTIC, REGULAR, REGULAR])
    energy[1] += 1e-6  # (a lie about the energy)
    state[2, 0] = np.nan
    res = _run(state, energy, 0.05, 100, scheme="S4")
    assert list(res.status) == [0, 1, 5] and res.steps[1] == 0
    on, ok = hh.start_on_section([-0.25, 0.8], [0.0, 0.0], 0.125)
    assert ok.tolist() == [True, False] and on[0, 2] == pytest.approx(0.42081, abs=1e-5)
    with pytest.raises(NonschwError, match="no time transformation"):
        _run(state[:1], energy[:1], 0.05, 10, alpha=1.5)
    # integrate for another system: its own parameters (E from the start by default), its own time
    res = api.integrate(system="henon-heiles", state=CHAOTIC[None, :4], step=0.05, until=10.0, threads=1)
    assert res.params[0, 0] == pytest.approx(0.125, abs=1e-5) and res.state[0, 4] == pytest.approx(10.0)
    start = CHAOTIC[None, :4]
    for bad, words in ((dict(state=start, vary={"L": [1.0]}), "varies the paper's parameters"),
                       (dict(), "starts from state"),
                       (dict(state=start, params=api.Params(E=0.9)), "its own parameters")):
        with pytest.raises(NonschwError, match=words):
            api.integrate(system="henon-heiles", threads=1, **bad)


# A system of this test alone: two uncoupled harmonic oscillators, H = T + V with
# T = (p_x^2 + p_y^2)/2 and V = (x^2 + w^2 y^2)/2 (w the one parameter), each part exact.
def _oscillator_kernel():
    from nonschw_ti._taichi import ti
    from nonschw_ti.integrators.composer import make_split_step

    @ti.func
    def kick(y: ti.template(), v: ti.template(), p: ti.template(), s):
        for k in ti.static(range(0, len(v), 4)):
            v[k + 2] -= s * v[k]
            v[k + 3] -= s * p[0] * p[0] * v[k + 1]
        y[2] -= s * y[0]
        y[3] -= s * p[0] * p[0] * y[1]
        return ti.math.inf

    @ti.func
    def drift(y: ti.template(), v: ti.template(), p: ti.template(), s):
        for k in ti.static(range(0, len(v), 4)):
            v[k] += s * v[k + 2]
            v[k + 1] += s * v[k + 3]
        y[0] += s * y[2]
        y[1] += s * y[3]
        y[4] += s
        return ti.math.inf

    @ti.func
    def energy_error(y: ti.template(), p: ti.template()):
        return ti.abs(0.5 * (y[2] * y[2] + y[3] * y[3] + y[0] * y[0] + p[0] * p[0] * y[1] * y[1]) - p[1])

    @ti.func
    def classify(y: ti.template(), bmin, escape_radius: ti.f64):
        return ti.select(ti.abs(y[0]) + ti.abs(y[1]) < ti.math.inf, 0, 5)

    return contract.KernelSide(make_step=lambda stages, fused, unroll, tangent: make_split_step(
        (kick, drift), stages, fused, unroll), energy_error=energy_error, classify=classify)


def _oscillator_h(state, params):
    s, p = np.atleast_2d(state), np.atleast_2d(params)
    return 0.5 * (s[:, 2] ** 2 + s[:, 3] ** 2 + s[:, 0] ** 2 + (p[:, 0] * s[:, 1]) ** 2)


OSCILLATOR = contract.System(
    name="test-oscillator", summary="two harmonic oscillators", citation="(a test)",
    state_names=("x", "y", "p_x", "p_y", "t"), param_names=("w", "E"), defaults=(1.5, 1.0),
    hamiltonian=_oscillator_h,
    gradient=lambda s, p: np.stack([s[:, 0], p[:, 0] ** 2 * s[:, 1], s[:, 2], s[:, 3]], axis=-1),
    energy=lambda p: np.atleast_2d(p)[:, 1], start_status=lambda s, p: np.zeros(len(s), np.int32),
    neighbour=lambda s, p, d0: (s + [d0, 0, 0, 0, 0], np.ones(len(s), bool)),
    kernel=_oscillator_kernel)


@pytest.fixture
def oscillator():
    contract.register(OSCILLATOR)
    try:
        yield OSCILLATOR
    finally:
        contract.unregister(OSCILLATOR.name)


@pytest.mark.parametrize("name", list(SCHEMES))
def test_a_system_defined_in_a_test_alone_runs_with_every_scheme(oscillator, name):
    w, t_end = 1.5, 10.0
    start = np.array([[1.0, 0.5, 0.0, 0.2, 0.0]])
    params = np.array([[w, float(_oscillator_h(start, [[w]])[0])]])
    exact = [math.cos(t_end), 0.5 * math.cos(w * t_end) + 0.2 / w * math.sin(w * t_end)]
    errors = []
    for step in (0.1, 0.05):
        res = api.integrate({"w": w, "E": params[0, 1]}, system="test-oscillator", state=start[:, :4], step=step,
                            until=t_end, scheme=name, threads=1)
        assert res.status[0] == 0 and res.state[0, 4] == pytest.approx(t_end, abs=1e-9)
        errors.append(max(abs(res.state[0, 0] - exact[0]), abs(res.state[0, 1] - exact[1])))
    order = SCHEMES[name].order
    assert errors[1] < 1e-2 and (errors[1] < 1e-12 or math.log2(errors[0] / errors[1]) > order - 0.7), errors
    fli = api.integrate(params, system="test-oscillator", state=start, step=0.05, until=10.0, scheme=name,
                        indicator="tangent", threads=1)
    assert fli.outputs["fli"][0] < 2  # (an oscillator is regular: no exponential growth)


def test_the_kernel_steps_the_system_it_is_given_not_the_one_registered_by_its_name():
    # an unregistered System runs; one that borrows a registered name (Henon-Heiles') runs its
    # own kernel: the exact oscillator solution, which Henon-Heiles' flows would not give
    w, t_end = 1.5, 10.0
    start = np.array([[1.0, 0.5, 0.0, 0.2, 0.0]])
    params = np.array([[w, float(_oscillator_h(start, [[w]])[0])]])
    exact = [math.cos(t_end), 0.5 * math.cos(w * t_end) + 0.2 / w * math.sin(w * t_end)]
    for row in (dataclasses.replace(OSCILLATOR, name="test-oscillator-unregistered"),
                dataclasses.replace(OSCILLATOR, name=hh.SYSTEM.name)):
        assert row.name not in contract.systems() or contract.get_system(row.name) is not row
        res = api.propagate(start, params, 0.01, 1000, system=row, threads=1)
        assert res.status[0] == 0 and res.state[0, 4] == pytest.approx(t_end, abs=1e-9)
        assert abs(res.state[0, 0] - exact[0]) < 1e-5 and abs(res.state[0, 1] - exact[1]) < 1e-5
    shipped = api.propagate(REGULAR[None], np.array([[0.125]]), 0.01, 1000, system=hh.SYSTEM.name, threads=1)
    assert shipped.status[0] == 0 and hh.SYSTEM.energy_error(shipped.state, [[0.125]])[0] < 1e-7  # (its own flows)
    assert hh.SYSTEM.kernel_for(alpha=0.0).options == ()  # (an option it lacks, given as 0: no option)
    with pytest.raises(NonschwError, match="no kernel option 'alpha'"):
        hh.SYSTEM.kernel_for(alpha=1.5)


def test_the_section_x_0_agrees_with_dop853_events():
    from nonschw_ti.indicators import Section

    state, energy = _on_energy([REGULAR, CHAOTIC])
    res = _run(state, energy, 0.01, 5000, scheme="S6-Yoshida", section=Section())  # t = 50
    assert res.section.names == ("y", "p_y", "w", "t", "dJ", "x", "p_x")

    def crossing(t, u):
        return u[0]
    crossing.direction = 1.0
    for k in range(2):
        pts = res.section.points(k)
        ref = solve_ivp(_rhs, (0.0, 50.0), state[k, :4], method="DOP853", rtol=1e-13, atol=1e-13, events=crossing)
        times, at = ref.t_events[0], ref.y_events[0]
        at, times = at[times > 1e-9], times[times > 1e-9]  # (the start lies on the plane)
        assert len(pts["y"]) == len(times) >= 5
        assert np.max(np.abs(pts["x"])) < 1e-12 and np.all(pts["p_x"] > 0) and np.max(pts["dJ"]) < 1e-10
        np.testing.assert_allclose(pts["t"], times, atol=1e-8)
        np.testing.assert_allclose(np.stack([pts["y"], pts["p_y"]], axis=1), at[:, [1, 3]], atol=1e-8)
    with pytest.raises(NonschwError, match="no theta"):
        _run(state, energy, 0.01, 10, section=Section(theta=1.0))


def _cli(*args):
    import os
    import subprocess
    import sys
    env = {**os.environ, "TI_SKIP_VERSION_CHECK": "ON"}
    return subprocess.run([sys.executable, "-m", "nonschw_ti", *args], capture_output=True, text=True, env=env,
                          timeout=300)


def test_one_orbit_of_another_system_from_the_command_line():
    import json

    start = ",".join(f"{x:.17g}" for x in CHAOTIC[:4])
    out = _cli("fli", "--system", "henon-heiles", "--state", start, "--method", "gali", "--until", "200", "--step",
               "0.05", "--json")
    assert out.returncode == 0, out.stderr
    got = json.loads(out.stdout)
    state, energy = _on_energy([CHAOTIC])
    api_run = _run(state, energy, 0.05, 4000, scheme="S4", indicator="gali")
    assert got["system"] == "henon-heiles" and got["t"] == pytest.approx(200.0) and got["status"] == "ok"
    assert [got[f"gali_{k}"] for k in (2, 3, 4)] == [float(api_run.outputs[f"gali_{k}"][0]) for k in (2, 3, 4)]
    # without --step and --until: the system's own, 0.05 to t = 1e4 (not the paper's sigma = 4)
    got = json.loads(_cli("fli", "--system", "henon-heiles", "--state", start, "--method", "tangent", "--json").stdout)
    assert got["steps"] == 200_000 and got["t"] == pytest.approx(1e4) and got["max_dJ"] < 1e-6
    # the stop at the threshold: the SALI of the chaotic orbit reaches 1e-8 well before t = 1000
    out = _cli("fli", "--system", "henon-heiles", "--state", start, "--method", "sali", "--until", "1000", "--step",
               "0.05", "--stop-at-threshold", "--json")
    got = json.loads(out.stdout)
    assert got["stopped_at_threshold"] and got["sali"] <= 1e-8 and 10 < got["t"] < 1000
    for bad, words in ((["--state", start, "--E", "0.9"], "--E is an option of the paper's metric"),
                       (["--state", "0,0.1,0.2"], "four phase coordinates"),
                       (["--state", start, "--param", "E=0.2"], "is not on the energy of henon-heiles"),
                       (["--state", start, "--param", "k=1"], "has the parameters E"),
                       (["--state", start, "--until", "-5"], "until = -5.0 must be finite and > 0"),
                       (["--state", start, "--step", "0"], "step = 0.0 must be finite and non-zero"),
                       (["--state", start, "--until", "1e30"], "too many"),
                       (["--state", "1e200,0,0,0"], "H is not a finite number there")):
        out = _cli("fli", "--system", "henon-heiles", *bad)
        assert out.returncode == 2 and words in out.stderr and "Traceback" not in out.stderr, out.stderr
        assert len(out.stderr.strip().splitlines()) == 1
    # a black hole's start must lie on H = -1/2: a p_theta off it by 1e-3 is refused, not run
    out = _cli("fli", "--system", "reissner-nordstrom", "--state", "15,1.5707963267948966,0,3.441")
    assert out.returncode == 2 and "is not on the energy of reissner-nordstrom" in out.stderr
