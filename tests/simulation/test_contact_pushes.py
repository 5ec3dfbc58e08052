"""A wall pushes back by default: the contact's lever arm, and the explicit measuring-only spring.

The 500 N/rad case: compliance (PD) control u = K (xr - x1) - D w1 against a stiff wall
at xc = 7 rad with the reference at 10 rad.  At rest the law balances the contact force
F through the lever arm r (u = r F), the joint spring twists by u / k_joint, and the wall
is compressed by F / k:

    x3 = xc + F / k,   x1 = x3 + r F / k_joint,   K (xr - x1) = r F
    =>  F = K (xr - xc) / (r (1 + K / k_joint) + K / k)

the (5.5)-(5.6) balance of servo stiffness K and wall stiffness r k (Nm/rad), written for
the flexible joint.  A spring that only measures (lever arm 0, the analysis model of
(5.8)-(5.9)) would let the arm reach xr = 10 rad with k (xr - xc) = 1500 N.
"""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest

from forcekit import ParameterError, ScenarioError
from forcekit.control import ComplianceController, ImpedanceController, butterworth_observer
from forcekit.analysis import observer_loop_equilibrium
from forcekit.models import IRB2000_LEVER_ARM, ContactSpring, irb2000_joint1
from forcekit.runtime import SimulatedJoint, run_loop
from forcekit.simulation import simulate, simulate_batch
from forcekit.studies import Scenario

WALL, XC, XR = 500.0, 7.0, 10.0          # N/rad, rad, rad
KP, KD = 0.2, 0.02                       # Nm/rad, Nm s/rad: a soft servo


def _k_joint(model) -> float:
    """Stiffness of the joint spring (Nm/rad) of (4.5): th1 = -k / J1, th4 = 1 / J1."""
    return -model.theta[0] / model.theta[3]


def compliance_rest_point(K, k, xr, xc, r, k_joint):
    """(x1, x3, F, u) where PD control rests against a spring wall through lever arm r."""
    F = K * (xr - xc) / (r * (1.0 + K / k_joint) + K / k)
    x3 = xc + F / k
    return x3 + r * F / k_joint, x3, F, r * F


@pytest.fixture(scope="module")
def joint():
    return irb2000_joint1()


def _wall_runs(joint, contact, duration=15.0):
    ctrl = ComplianceController(K=KP, D=KD)
    kw = dict(duration=duration, reference=XR, contact=contact, surface=XC)
    compiled = simulate(joint, ctrl, **kw)
    python = simulate(joint, ctrl, engine="python", **kw)
    robot = SimulatedJoint(joint, contact=contact, surface=XC)
    loop = run_loop(ctrl, robot, duration=duration, reference=XR, clock="simulated")
    return compiled, python, robot, loop


def test_a_stiff_wall_stops_compliance_control_at_the_balance_of_stiffnesses(joint):
    # (a) the default spring pushes: the arm rests inside the wall's compression,
    # where the servo's K (xr - x1) holds r F -- not at the reference
    compiled, python, robot, loop = _wall_runs(joint, ContactSpring(k=WALL))
    x1, x3, F, u = compliance_rest_point(KP, WALL, XR, XC, IRB2000_LEVER_ARM, _k_joint(joint))
    assert XC < x3 < XC + 0.25 and 50.0 < F < 150.0            # far from 10 rad, 1500 N
    end = compiled.x[-1]
    assert end[2] == pytest.approx(x3, abs=1e-6)
    assert end[0] == pytest.approx(x1, abs=1e-6)
    assert compiled.force[-1] == pytest.approx(F, rel=1e-6)
    assert compiled.u[-2] == pytest.approx(u, rel=1e-6)
    assert compiled.force[-1] == pytest.approx(WALL * (end[2] - XC), rel=1e-12)
    assert compiled.events.shape[0] >= 1                         # the contact was located
    # both engines and the runtime's simulated joint agree
    np.testing.assert_allclose(python.x, compiled.x, rtol=0, atol=1e-9)
    np.testing.assert_allclose(python.force, compiled.force, rtol=0, atol=1e-7)
    assert loop.completed
    np.testing.assert_array_equal(robot.states, python.x)
    np.testing.assert_array_equal(loop.force, python.force_measured)


def test_a_measuring_only_spring_is_the_analysis_model_of_5_8(joint):
    # (c) explicit and named; the arm does not feel the wall, as in (5.8)-(5.9)
    probe = ContactSpring.measuring_only(k=WALL)
    assert probe.lever_arm == 0.0 and not probe.acts_on_arm and ContactSpring(k=WALL).acts_on_arm
    compiled, python, robot, loop = _wall_runs(joint, probe, duration=30.0)
    for x in (compiled.x[-1], python.x[-1], robot.states[-1]):
        assert x[2] == pytest.approx(XR, abs=1e-6) and x[0] == pytest.approx(XR, abs=1e-6)
    assert compiled.force[-1] == pytest.approx(WALL * (XR - XC), rel=1e-6)   # 1500 N, measured only
    # (5.8)-(5.9): with the force out of the plant, the arm moves as in free motion
    free = simulate(joint, ComplianceController(K=KP, D=KD), duration=30.0, reference=XR)
    np.testing.assert_allclose(compiled.x, free.x, rtol=0, atol=1e-12)
    assert compiled.events.shape[0] == 0                         # nothing to locate
    np.testing.assert_array_equal(robot.states, python.x)


def test_the_thesis_screen_still_gives_5_5_5_6_through_the_pi_law(joint):
    # the impedance law's integrator removes the lever's offset: Fig 5.4's K = 5 point
    ctrl = ImpedanceController(K=5.0, D=1.0, Kc=0.02, Ti=2.0)
    end = simulate(joint, ctrl, duration=30.0, reference=10.0, contact=ContactSpring(),
                   surface=7.0).final()
    assert end["force"] == pytest.approx(7.5, rel=1e-3) and end["x3"] == pytest.approx(8.5, rel=1e-3)


_TOML = """
[scenario]
name = "wall"
title = "compliance control against a stiff wall"
source = "Henriksson 2000, eqs. (5.5)-(5.6)"
duration = 15.0
[model]
preset = "irb2000_joint1"
[contact]
k = 500.0
{contact}
[surface]
position = 7.0
[reference]
value = 10.0
[controller]
type = "compliance"
K = 0.2
D = 0.02
"""


def _scenario(tmp_path, contact_lines: str) -> Scenario:
    path = tmp_path / "wall.toml"
    path.write_text(_TOML.replace("{contact}", contact_lines))
    return Scenario.from_file(path)


def test_a_scenario_without_the_field_gets_a_spring_that_pushes(tmp_path, joint):
    # (b) [contact] with only k: the default lever arm, and the run rests at the balance point
    spec = _scenario(tmp_path, "").runs[0]
    assert spec.contact == ContactSpring(k=500.0) and spec.contact.lever_arm == IRB2000_LEVER_ARM
    res = simulate(joint, spec.controller, duration=spec.duration, reference=spec.reference,
                   contact=spec.contact, surface=spec.surface)
    _, x3, F, _ = compliance_rest_point(KP, WALL, XR, XC, IRB2000_LEVER_ARM, _k_joint(joint))
    assert res.x[-1, 2] == pytest.approx(x3, abs=1e-6) and res.force[-1] == pytest.approx(F, rel=1e-6)


def test_a_run_may_choose_its_own_contact(tmp_path):
    runs = """
[[runs]]
label = "pushes"
[[runs]]
label = "measures"
contact = { measuring_only = true }
[[runs]]
label = "longer lever"
contact = { lever_arm = 0.012 }
"""
    path = tmp_path / "runs.toml"
    path.write_text(_TOML.replace("{contact}", "lever_arm = 0.006") + runs)
    pushes, measures, longer = Scenario.from_file(path).runs
    assert pushes.contact.acts_on_arm and not measures.contact.acts_on_arm
    assert longer.contact.lever_arm == 0.012
    path.write_text(_TOML.replace("{contact}", "measuring_only = true") + runs)
    assert Scenario.from_file(path).runs[2].contact.lever_arm == 0.012


def test_scenario_contact_keys(tmp_path):
    assert _scenario(tmp_path, "lever_arm = 0.01").runs[0].contact.lever_arm == 0.01
    spec = _scenario(tmp_path, "measuring_only = true").runs[0]
    assert spec.contact == ContactSpring.measuring_only(k=500.0)
    assert _scenario(tmp_path, "measuring_only = false").runs[0].contact.lever_arm == IRB2000_LEVER_ARM
    for lines, match in (("measuring_only = true\nlever_arm = 0.006", r"contact\.lever_arm = 0\.006"),
                         ("measuring_only = false\nlever_arm = 0.0", r"contact\.lever_arm = 0\.0"),
                         ('measuring_only = "yes"', r"contact\.measuring_only = 'yes': expected true or false"),
                         ("lever_arm = -0.1", r"contact\.lever_arm = -0\.1"),
                         ("lever = 0.1", r"unknown key contact\.lever = 0\.1: expected one of k, damping, "
                                         r"lever_arm, measuring_only"),
                         ("lever_arm = 0.006\nload_gain = 0.006", r"both lever_arm and load_gain")):
        with pytest.raises(ScenarioError, match=match), warnings.catch_warnings():
            warnings.simplefilter("ignore", DeprecationWarning)
            _scenario(tmp_path, lines)


# --- (d) the deprecated name --------------------------------------------------------------

def test_load_gain_is_a_deprecated_alias_of_lever_arm(tmp_path, joint):
    with pytest.warns(DeprecationWarning, match="lever_arm"):
        old = ContactSpring(k=WALL, load_gain=0.01)
    assert old == ContactSpring(k=WALL, lever_arm=0.01)
    with pytest.warns(DeprecationWarning, match="lever_arm"):
        assert old.load_gain == 0.01
    with pytest.raises(ParameterError, match="expected only lever_arm"):
        ContactSpring(k=WALL, lever_arm=0.01, load_gain=0.01)
    with pytest.raises(ParameterError, match=r"ContactSpring\.load_gain = -1\.0"):
        with pytest.warns(DeprecationWarning):
            ContactSpring(k=WALL, load_gain=-1.0)
    # in a scenario file
    with pytest.warns(DeprecationWarning, match=r"contact\.load_gain is deprecated"):
        spec = _scenario(tmp_path, "load_gain = 0.01").runs[0]
    assert spec.contact == old
    # the observers, the observer table, the loop equilibrium and the sweeps
    with pytest.warns(DeprecationWarning, match="lever_arm"):
        ob = butterworth_observer(joint, 110, load_gain=0.006)
    np.testing.assert_array_equal(ob.Gf, butterworth_observer(joint, 110, lever_arm=0.006).Gf)
    with pytest.warns(DeprecationWarning):
        assert ob.load_gain == ob.lever_arm == 0.006
    from forcekit.control import ObserverComplianceController, lqr_design
    law = ObserverComplianceController(lqr_design(joint, K=40, D=1, R=1000), ob)
    with pytest.warns(DeprecationWarning, match="lever_arm"):
        eq_old = observer_loop_equilibrium(joint, law, reference=0.0, load_gain=0.006, external_force=50.0)
    eq_new = observer_loop_equilibrium(joint, law, reference=0.0, lever_arm=0.006, external_force=50.0)
    np.testing.assert_array_equal(eq_old.x, eq_new.x)
    ctrl = ComplianceController(K=KP, D=KD)
    kw = dict(duration=0.5, reference=XR, contact=ContactSpring(k=WALL), surface=6.9)
    with pytest.warns(DeprecationWarning, match="lever_arm"):
        old_sweep = simulate_batch(joint, ctrl, params={"load_gain": [0.0, 0.01]}, **kw)
    new_sweep = simulate_batch(joint, ctrl, params={"lever_arm": [0.0, 0.01]}, **kw)
    np.testing.assert_array_equal(old_sweep.final_state, new_sweep.final_state)
    assert new_sweep.final_state[0, 2] != new_sweep.final_state[1, 2]


def test_observer_loop_equilibrium_defaults_to_the_springs_lever_arm(joint):
    # the stationary point of the loop the simulator runs with the default spring
    from forcekit.control import ObserverComplianceController, lqr_design
    law = ObserverComplianceController(lqr_design(joint, K=40, D=1, R=1000), butterworth_observer(joint, 110))
    default = observer_loop_equilibrium(joint, law, reference=0.0, k=5.0, xc=-3.0)
    explicit = observer_loop_equilibrium(joint, law, reference=0.0, lever_arm=ContactSpring().lever_arm,
                                         k=5.0, xc=-3.0)
    np.testing.assert_array_equal(default.x, explicit.x)
    assert math.isclose(default.u, IRB2000_LEVER_ARM * default.force, rel_tol=1e-9)
