"""Observer impedance control with integral action: a load-torque state in the observer."""

from __future__ import annotations

import math

import numpy as np
import pytest

from forcekit import ParameterError
from forcekit.control import (
    LoadObserverDesign,
    Measurement,
    ObserverImpedanceController,
    ObserverIntegralImpedanceController,
    butterworth_observer,
    butterworth_poles,
    load_compensation,
    load_observer,
    lqr_design,
)
from forcekit.models import ContactSpring, irb2000_joint1
from forcekit.simulation import replay, simulate

JOINT = irb2000_joint1()
FEEDBACK = lqr_design(JOINT, K=15, D=1, R=1000)     # Fig 6.3
OBSERVER = load_observer(JOINT, 110)


def test_observer_poles_are_the_butterworth_pattern_mapped_exactly():
    np.testing.assert_allclose(np.sort_complex(OBSERVER.poles), butterworth_poles(5, 110), atol=1e-6)
    est = OBSERVER.augmented.discrete_poles
    np.testing.assert_allclose(np.sort_complex(est), np.sort_complex(np.exp(butterworth_poles(5, 110) * 0.005)),
                               atol=1e-9)
    # the augmented model: the sampled joint, the load's sampled column, the load held
    Phi = OBSERVER.augmented.Phi
    ref = butterworth_observer(JOINT, 110)
    np.testing.assert_allclose(Phi[:4, :4], ref.Phi, atol=1e-12)
    np.testing.assert_allclose(Phi[4], [0, 0, 0, 0, 1], atol=1e-12)


def test_load_compensation_is_the_static_holding_torque():
    # (4.7) at rest under a load d on the arm: th7 (x1 - x3) + B_load[3] d = 0 and
    # th1 (x1 - x3) + th4 u = 0, so x1 - x3 = -B_load[3]/th7 per Nm and u = 1 Nm per Nm;
    # N = u_d + l1 (x1 - x3)_d
    t1, t4, t7 = JOINT.theta[0], JOINT.theta[3], JOINT.theta[6]
    deflection = -JOINT.B_load[3] / t7
    u_d = -t1 * deflection / t4
    assert u_d == pytest.approx(1.0, rel=1e-12)
    want = u_d + FEEDBACK.L[0] * deflection
    assert load_compensation(FEEDBACK, JOINT.B_load) == pytest.approx(want, rel=1e-12)


def _reference_step(law, z, u_prev, f_prev, started, y, F, r):
    """The law written out in matrices (Franklin, Powell & Workman, sec. 8.2.2)."""
    ob = law.observer.augmented
    if started:
        z = ob.Phi @ z + ob.Gu * u_prev + ob.Gf * f_prev
    z = z + ob.Kc * (y - z[0])
    L = law.feedback.L
    v = -L @ (z[:4] - np.array([r, 0.0, r, 0.0])) - law.c * F + law.load_gain * z[4]
    return z, float(np.clip(v, -law.torque_limit, law.torque_limit))


@pytest.mark.parametrize("lever_arm", [0.0, 0.006])
def test_kernel_equals_the_matrix_reference(lever_arm):
    law = ObserverIntegralImpedanceController(FEEDBACK, load_observer(JOINT, 110, lever_arm=lever_arm),
                                              torque_limit=0.3)
    rng = np.random.default_rng(7)
    s = law.initial_state(0.2, 1.0)
    z, u, f, started = law.estimate(s).copy(), 0.0, 0.0, False
    saturated = 0
    for i in range(400):
        y, F, r = 0.2 + 0.3 * rng.normal(), abs(rng.normal(4.0, 2.0)), 1.0
        got = law.step(s, Measurement(t=i * law.Ts, position=y, force=F, reference=r))
        z, want = _reference_step(law, z, u, f, started, y, F, r)
        u, f, started = want, F, True
        saturated += abs(want) == law.torque_limit
        assert got == pytest.approx(want, rel=1e-10, abs=1e-12)
        np.testing.assert_allclose(law.estimate(s), z, rtol=1e-10, atol=1e-10)
    assert 0 < saturated < 400     # both regimes were exercised
    view = law.state_view(s)
    assert view.load_estimate == law.estimate(s)[4] and view.velocity_estimate == law.estimate(s)[1]


def _contact_run(law, duration=6.0):
    return simulate(JOINT, law, duration=duration, reference=0.0, contact=ContactSpring(k=5.0, lever_arm=0.006),
                    surface=-3.0, x0=[-3.5, 0.0, -3.5, 0.0])


def test_integral_action_removes_the_offset_of_sec_6_3():
    # Fig 6.3's loop (K = 15, k = 5, xc = -3, xr = 0): the designed rest (5.5)-(5.6) is
    # x_inf = -0.75 rad, F_inf = 11.25 N; the force on the arm (lever arm 0.006 m) moves
    # today's law off it, the load state brings the new one back
    law = ObserverIntegralImpedanceController(FEEDBACK, OBSERVER, torque_limit=0.6)
    x_inf, F_inf = law.equilibrium(contact=ContactSpring(k=5.0), reference=0.0, surface=-3.0)
    assert (x_inf, F_inf) == pytest.approx((-0.75, 11.25), rel=1e-12)
    new = _contact_run(law)
    assert new.x[-1, 2] == pytest.approx(x_inf, abs=1e-6)
    assert new.force[-1] == pytest.approx(F_inf, abs=1e-5)
    # at rest the estimate is exact: the load is the torque the force puts on the arm, and
    # the velocity estimate is unbiased (today's stays near 0.5 rad/s, fig6.3.toml)
    states, _ = replay(law, new)
    view = law.state_view(states[-1])
    assert view.load_estimate == pytest.approx(0.006 * F_inf, rel=1e-6)
    assert abs(view.velocity_estimate) < 1e-6
    np.testing.assert_allclose(view.observer_state, new.x[-1], atol=1e-6)
    old = _contact_run(ObserverImpedanceController(FEEDBACK, butterworth_observer(JOINT, 110), torque_limit=0.6))
    assert abs(old.x[-1, 2] - x_inf) > 0.1 * abs(x_inf)     # today's law: tens of percent off


def test_refuses_the_four_state_observer():
    with pytest.raises(ParameterError, match="expected a LoadObserverDesign"):
        ObserverIntegralImpedanceController(FEEDBACK, butterworth_observer(JOINT, 110))
    with pytest.raises(ParameterError, match="force_scaling"):
        ObserverIntegralImpedanceController(FEEDBACK, OBSERVER, force_scaling=-1.0)
    with pytest.raises(ParameterError, match="left half-plane"):
        load_observer(JOINT, poles=[1.0, -2, -3, -4, -5])
    assert isinstance(OBSERVER, LoadObserverDesign) and math.isclose(OBSERVER.Ts, 0.005)
