"""Passivity of the driving-point admittance: sweep vs LMI, witnesses, passive designs."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from forcekit import ParameterError
from forcekit.analysis import (ContactLoop, PassiveEnvironment, coupled_matrix, driving_point_admittance,
                               impedance_contact_loop, observer_contact_loop, passivity, simulate_coupled)
from forcekit.control import butterworth_observer, lqr_design

THESIS = {"Kc": 0.02, "K": 5.0, "D": 1.0, "xc": 7.0, "xr": 10.0}


def _thesis_loops(model, lever_arm: float = 0.0) -> dict[str, ContactLoop]:
    """The built-in laws at the thesis' parameters: (5.8), (5.9), and (6.8) with Fig 6.2's design."""
    design = lqr_design(model, K=40, D=1, R=1000)
    observer = butterworth_observer(model, 110)
    return {
        "P (5.8)": impedance_contact_loop(model, controller="p", lever_arm=lever_arm, **THESIS),
        "PI (5.9)": impedance_contact_loop(model, controller="pi", Ti=2.0, lever_arm=lever_arm, **THESIS),
        "observer (6.8)": observer_contact_loop(model, design, observer, xc=7.0, xr=10.0,
                                                lever_arm=lever_arm),
    }


def _dense_min_real(loop: ContactLoop) -> float:
    Y = driving_point_admittance(loop)
    w = np.concatenate([np.geomspace(1e-3, 1e5, 200_001), [0.0]])
    return float(Y.frequency_response(w).real.min())


@pytest.fixture(scope="module")
def thesis_results(preset):
    return {name: passivity(loop) for name, loop in _thesis_loops(preset).items()}


@pytest.fixture(scope="module", params=["P impedance, lever arm 0.1 m", "compliance, lever arm 0.006 m"])
def passive_loop(preset, request):
    if request.param.startswith("P"):
        # P impedance at the thesis' gains, the contact force reaching the arm through 0.1 m
        return impedance_contact_loop(preset, controller="p", lever_arm=0.1, **THESIS)
    # low-gain PD, no force feedback, the force on the arm through the IRB2000 lever arm
    from forcekit.analysis import contact_loop
    from forcekit.control import ComplianceController

    return contact_loop(ComplianceController(K=0.1, D=0.02, velocity="true"), preset, surface=7.0,
                        reference=10.0, lever_arm=0.006)


# --- the sweep and the LMI agree ----------------------------------------------------------------

@pytest.mark.parametrize("name", ["P (5.8)", "PI (5.9)", "observer (6.8)"])
def test_sweep_and_lmi_agree_on_every_thesis_law(thesis_results, preset, name):
    res = thesis_results[name]
    assert res.hurwitz and res.agree and not res.passive
    assert res.status == "not passive"
    # the LMI's bound and the sweep's value bracket the true minimum, and are close
    assert res.lmi_margin <= res.margin + 1e-12
    assert abs(res.lmi_margin - res.margin) <= 1e-3 * abs(res.margin)
    dense = _dense_min_real(_thesis_loops(preset)[name])
    assert res.lmi_margin <= dense + 1e-12                  # a lower bound on every Re Y(jw)
    assert res.margin <= dense + 1e-6 * abs(dense)          # the polished sweep finds the minimum
    # the arm's resonance: the loop gives energy to the environment near 141 rad/s
    assert 120.0 < res.frequency < 160.0


@pytest.mark.parametrize("lever_arm", [0.006])
def test_sweep_and_lmi_agree_when_the_arm_feels_the_force(preset, lever_arm):
    for name, loop in _thesis_loops(preset, lever_arm).items():
        res = passivity(loop)
        assert res.agree, (name, res.reason)
        if not res.passive:
            assert abs(res.lmi_margin - res.margin) <= 1e-3 * abs(res.margin), name


def test_result_to_dict_is_json(thesis_results):
    import json

    doc = thesis_results["PI (5.9)"].to_dict()
    text = json.dumps(doc, allow_nan=False)
    back = json.loads(text)
    assert back["status"] == "not passive" and back["witness"]["confirmed"] is True
    assert back["margin"] < 0 and back["frequency"] > 0


@pytest.mark.parametrize("g", [0.0, pytest.param(0.006, marks=pytest.mark.slow)])
def test_sweep_and_lmi_agree_on_every_built_in_law(preset, g):
    """Every law of forcekit.control through analysis.contact_loop (the study's list)."""
    from forcekit.analysis import contact_loop
    from forcekit.studies._passivity_study import thesis_laws

    seen = set()
    for _ in (g,):
        for label, (law, xc, ref) in thesis_laws(preset).items():
            loop = contact_loop(law, preset, surface=xc, reference=ref, lever_arm=g)
            res = passivity(loop)
            assert res.agree, (label, g, res.reason)
            seen.add(type(law).__name__)
            if res.passive:
                # only a law whose force enters nothing, at lever arm 0
                assert g == 0.0 and not np.any(loop.force_input), label
            else:
                assert res.witness is not None and res.witness.confirmed, (label, g)
    assert len(seen) == 5


def test_a_loop_the_force_does_not_reach_is_trivially_passive(preset):
    from forcekit.analysis import contact_loop
    from forcekit.control import ComplianceController

    loop = contact_loop(ComplianceController(K=0.1, D=0.02), preset, surface=7.0, reference=10.0)
    res = passivity(loop)
    assert res.passive and res.agree and "enters nothing" in res.reason


def test_a_loop_that_drifts_in_free_space_is_never_passive(preset):
    """Direct force control integrates the force error: M has an eigenvalue 0 that Y does not see."""
    from forcekit.analysis import contact_loop
    from forcekit.control import DirectForceController

    law = DirectForceController(force_gain=0.2, force_integral_time=0.1, position_gain=1.0, velocity_gain=0.05)
    loop = contact_loop(law, preset, surface=7.0, reference=6.0)
    assert abs(np.linalg.eigvals(loop.M).real.max()) < 1e-9
    res = passivity(loop)
    assert not res.passive and not res.hurwitz and res.agree and "drifts" in res.reason
    assert res.witness is not None and res.witness.confirmed


# --- a non-passive design: the witness destabilises it ---------------------------------------------

def test_the_witness_destabilises_the_pi_loop_5_9(thesis_results, preset):
    res = thesis_results["PI (5.9)"]
    wit = res.witness
    assert wit is not None and wit.confirmed
    env = wit.environment
    assert env.damping > 0 and env.mass >= 0 and env.stiffness >= 0 and (env.mass > 0 or env.stiffness > 0)
    assert wit.frequency == res.frequency
    assert wit.growth_rate > 0 and np.max(np.real(wit.eigenvalues)) == wit.growth_rate
    # a new integration, from another initial state, grows at the eigenvalues' rate
    loop = _thesis_loops(preset)["PI (5.9)"]
    sim = simulate_coupled(loop, env, 8.0 / wit.growth_rate, seed=7)
    assert sim["growth"] > 100.0
    assert sim["rate"] == pytest.approx(wit.growth_rate, rel=0.05)


@pytest.mark.parametrize("name", ["P (5.8)", "observer (6.8)"])
def test_every_thesis_law_has_a_confirmed_witness(thesis_results, name):
    wit = thesis_results[name].witness
    assert wit is not None and wit.confirmed and wit.simulated_growth > 100.0


def test_the_witness_starts_from_poles_on_the_axis(thesis_results, preset):
    """With the damper b = Re(-1/Y(jw0)) the attached loop has the poles +-j w0 exactly."""
    loop = _thesis_loops(preset)["PI (5.9)"]
    res = thesis_results["PI (5.9)"]
    w0 = res.frequency
    y0 = complex(driving_point_admittance(loop).frequency_response([w0])[0])
    z0 = -1.0 / y0
    env = res.witness.environment
    on_axis = PassiveEnvironment(mass=env.mass, stiffness=env.stiffness, damping=z0.real)
    assert complex(on_axis.impedance(1j * w0)) == pytest.approx(z0, rel=1e-9)
    eig = np.linalg.eigvals(coupled_matrix(loop, on_axis))
    nearest = eig[np.argmin(np.abs(eig - 1j * w0))]
    assert abs(nearest - 1j * w0) <= 1e-6 * w0


def test_coupled_matrix_closes_one_plus_y_z(preset):
    """Every eigenvalue of the attached loop solves 1 + Y(s) Z_e(s) = 0 (or is a pole of Y)."""
    loop = _thesis_loops(preset, lever_arm=0.006)["P (5.8)"]
    Y = driving_point_admittance(loop)
    env = PassiveEnvironment(mass=0.3, damping=2.0, stiffness=40.0, maxwell=((300.0, 5.0),))
    for s in np.linalg.eigvals(coupled_matrix(loop, env)):
        y = complex(Y.C @ np.linalg.solve(s * np.eye(Y.order) - Y.A, Y.B.astype(complex)))
        assert abs(1 + y * complex(env.impedance(s))) <= 1e-6 * max(1.0, abs(y * env.impedance(s)))


# --- a passive design: random passive environments never destabilise it ---------------------------

def test_the_p_loop_with_a_lever_arm_is_passive(passive_loop):
    res = passivity(passive_loop)
    assert res.passive and res.agree and res.witness is None
    assert res.verification["passed"]
    assert res.certificate is not None and np.linalg.eigvalsh(res.certificate)[0] > 0
    assert _dense_min_real(passive_loop) >= 0.0
    # the storage in the loop's own units: P B = C^T for the realisation (M, -f, e_v)
    Y = driving_point_admittance(passive_loop)
    np.testing.assert_allclose(res.certificate @ Y.B, Y.C, atol=1e-9 * np.linalg.norm(res.certificate @ Y.B))


_positive = st.floats(1e-2, 1e4, allow_nan=False, allow_infinity=False)
_environments = st.builds(
    PassiveEnvironment,
    mass=st.one_of(st.just(0.0), st.floats(1e-4, 10.0)),
    damping=st.one_of(st.just(0.0), st.floats(1e-3, 100.0)),
    stiffness=st.one_of(st.just(0.0), _positive),
    maxwell=st.lists(st.tuples(_positive, st.floats(1e-2, 100.0)), max_size=2).map(tuple),
)


@settings(max_examples=50, deadline=None, derandomize=True)
@given(env=_environments)
def test_random_passive_environments_never_destabilise_a_passive_loop(passive_loop, env):
    eig = np.linalg.eigvals(coupled_matrix(passive_loop, env))
    assert eig.real.max() < 0, env.describe()


def test_the_one_sided_contact_of_a_passive_loop_settles(passive_loop):
    """The one-sided spring is passive too: from rest at 0 the arm hits walls of any stiffness and settles."""
    from scipy.integrate import solve_ivp

    loop = passive_loop
    M, m, f, p, vel, xc = loop.M, loop.m, loop.force_input, loop.position, loop.velocity, loop.surface
    for k, c in ((5.0, 0.0), (500.0, 1.0), (5e3, 0.0)):
        def rhs(_t, z, k=k, c=c):
            F = k * (z[p] - xc) + c * z[vel] if z[p] > xc else 0.0
            return M @ z + m + f * F
        sol = solve_ivp(rhs, (0.0, 15.0), np.zeros(loop.n), method="LSODA", rtol=1e-8, atol=1e-10)
        z_end, z_star = sol.y[:, -1], loop.equilibrium(k, c)
        assert np.linalg.norm(z_end - z_star) < 1e-3 * np.linalg.norm(z_star), (k, c)


# --- constructed cases with known answers -------------------------------------------------------------

def _mass_spring_damper_robot(m: float, D: float, K: float, extra_lag: float | None = None) -> ContactLoop:
    """A mass held by a PD law, pushed by the contact: Y = s / (m s^2 + D s + K) (positive real).

    With ``extra_lag`` the force is felt through a first-order lag 1/(tau s + 1): no longer passive.
    """
    if extra_lag is None:
        M = np.array([[0.0, 1.0], [-K / m, -D / m]])
        return ContactLoop(M, np.zeros(2), np.array([0.0, -1.0 / m]), position=0, velocity=1, surface=1.0)
    tau = extra_lag
    M = np.array([[0.0, 1.0, 0.0], [-K / m, -D / m, -1.0 / m], [0.0, 0.0, -1.0 / tau]])
    return ContactLoop(M, np.zeros(3), np.array([0.0, 0.0, 1.0 / tau]), position=0, velocity=1, surface=1.0)


def test_a_mass_spring_damper_robot_is_passive():
    loop = _mass_spring_damper_robot(2.0, 3.0, 50.0)
    res = passivity(loop)
    assert res.passive and res.agree and res.margin >= 0


def test_a_lagged_force_is_not_passive_and_the_margin_is_exact():
    m, D, K, tau = 1.0, 1.0, 100.0, 0.05
    loop = _mass_spring_damper_robot(m, D, K, extra_lag=tau)
    res = passivity(loop)
    w = np.geomspace(1e-2, 1e4, 400_001)
    s = 1j * w
    exact = (s / ((m * s ** 2 + D * s + K) * (tau * s + 1))).real
    assert not res.passive and res.agree
    assert res.margin == pytest.approx(exact.min(), rel=1e-6)
    assert res.frequency == pytest.approx(w[np.argmin(exact)], rel=1e-3)
    assert res.witness is not None and res.witness.confirmed


def test_an_unstable_loop_is_destabilised_by_no_environment_at_all():
    M = np.array([[0.0, 1.0], [-1.0, 0.5]])                 # negative damping in free space
    loop = ContactLoop(M, np.zeros(2), np.array([0.0, -1.0]), position=0, velocity=1, surface=1.0)
    res = passivity(loop)
    assert not res.passive and not res.hurwitz and "unstable" in res.reason
    wit = res.witness
    assert wit.environment == PassiveEnvironment() and wit.growth_rate == pytest.approx(0.25)
    assert wit.confirmed


# --- bad input ---------------------------------------------------------------------------------

def test_bad_input_is_refused(passive_loop):
    with pytest.raises(ParameterError, match="expected a ContactLoop"):
        passivity(passive_loop.at(5.0))
    sampled = ContactLoop(np.eye(2) * 0.5, np.zeros(2), np.array([0.0, 1.0]), position=0, velocity=1,
                          surface=1.0, sampling_period=0.005)
    with pytest.raises(ParameterError, match="sampled"):
        passivity(sampled)
    with pytest.raises(ParameterError, match="frequencies"):
        passivity(passive_loop, frequencies=[1.0, math.nan, 3.0])
    with pytest.raises(ParameterError, match="frequencies"):
        passivity(passive_loop, frequencies=[-1.0, 2.0, 3.0])
    with pytest.raises(ParameterError, match="solver"):
        passivity(passive_loop, solver="NO_SUCH_SOLVER")
    with pytest.raises(ParameterError, match="mass"):
        PassiveEnvironment(mass=-1.0)
    with pytest.raises(ParameterError, match="maxwell"):
        PassiveEnvironment(maxwell=((1.0, 0.0),))
    with pytest.raises(ParameterError, match="duration"):
        simulate_coupled(passive_loop, PassiveEnvironment(), 0.0)


@pytest.mark.slow
def test_the_passivity_study_passes_and_draws():
    from forcekit.report import draw_figure
    from forcekit.studies import load_scenario

    outcome = load_scenario("passivity").run()
    assert outcome.passed and len(outcome.checks) >= 16
    assert draw_figure(outcome.figures[0]) is not None
