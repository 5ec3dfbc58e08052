"""Observer-based force control, thesis eqs. (6.3), (6.8)-(6.10), as discrete controllers."""

from __future__ import annotations

import math

import numpy as np
import pytest

from forcekit import ParameterError
from forcekit.analysis import observer_loop_equilibrium
from forcekit.control import (
    Measurement,
    ObserverComplianceController,
    ObserverDirectForceController,
    ObserverImpedanceController,
    butterworth_observer,
    lqr_design,
)
from forcekit.models import ContactSpring
from forcekit.simulation import replay, simulate



@pytest.fixture(scope="module")
def designs(preset):
    ob = butterworth_observer(preset, 110)
    return {K: lqr_design(preset, K=K, D=1) for K in (5.0, 15.0, 40.0)}, ob


def _with_estimate(ctrl, xh, q0=0.0, r0=0.0):
    s = ctrl.initial_state(q0, r0)
    s[:4] = xh
    return s


XH = np.array([0.4, -0.7, 0.35, 0.2])


def _estimator(ob, xh, y, u_prev=None, F_prev=None):
    """One sample of the current estimator: predict (not at the first sample), then correct with y."""
    if u_prev is not None:
        xh = ob.Phi @ xh + ob.Gu * u_prev + ob.Gf * F_prev
    return xh + ob.Kc * (y - xh[0])


@pytest.mark.parametrize("lever_arm", [0.0, 0.006], ids=["thesis-observer", "force-aware"])
def test_compliance_law_is_minus_L_times_the_corrected_estimate(preset, designs, lever_arm):
    fbs, _ = designs
    fb, ob = fbs[5.0], butterworth_observer(preset, 110, lever_arm=lever_arm)
    ctrl = ObserverComplianceController(fb, ob)
    x_ref = np.array([1.0, 0.0, 1.0, 0.0])
    s = _with_estimate(ctrl, XH)
    # first sample: no prediction, the estimate is corrected with y_0 before u_0 is computed
    u = ctrl.step(s, Measurement(t=0.0, position=0.41, force=2.0, reference=1.0))
    xh = _estimator(ob, XH, 0.41)
    np.testing.assert_allclose(ctrl.estimate(s), xh, rtol=1e-14)
    assert u == pytest.approx(-fb.L @ (xh - x_ref), rel=1e-14)  # (6.9); the force is ignored
    # next sample: predict with the exactly sampled plant (u_0, and F_0 if force-aware), correct with y_1
    u1 = ctrl.step(s, Measurement(t=ctrl.Ts, position=0.43, force=2.5, reference=1.0))
    xh1 = _estimator(ob, xh, 0.43, u, 2.0)
    np.testing.assert_allclose(ctrl.estimate(s), xh1, rtol=1e-13, atol=1e-15)
    assert u1 == pytest.approx(-fb.L @ (xh1 - x_ref), rel=1e-13)
    if lever_arm == 0.0:
        np.testing.assert_array_equal(ob.Gf, 0.0)
    else:  # the force term of the prediction is really there
        assert np.abs(xh1 - _estimator(ob, xh, 0.43, u, 0.0)).max() > 1e-6


def test_impedance_law_adds_minus_c_F(designs):
    fbs, ob = designs
    fb = fbs[40.0]
    x_ref = np.array([1.0, 0.0, 1.0, 0.0])
    m = Measurement(t=0.0, position=0.41, force=2.0, reference=1.0)
    xh = _estimator(ob, XH, 0.41)
    ctrl = ObserverImpedanceController(fb, ob)
    s = _with_estimate(ctrl, XH)
    u = ctrl.step(s, m)
    assert u == pytest.approx(-fb.L @ (xh - x_ref) - fb.c * 2.0, rel=1e-14)  # (6.8)
    assert ctrl.c == fb.c == pytest.approx(0.005, rel=0.01)
    own = ObserverImpedanceController(fb, ob, force_scaling=0.02)
    assert own.step(_with_estimate(own, XH), m) == pytest.approx(-fb.L @ (xh - x_ref) - 0.02 * 2.0, rel=1e-14)
    # the next sample's law acts on the estimate corrected with that sample's position
    u1 = ctrl.step(s, Measurement(t=ctrl.Ts, position=0.43, force=2.5, reference=1.0))
    xh1 = _estimator(ob, xh, 0.43, u, 2.0)
    assert u1 == pytest.approx(-fb.L @ (xh1 - x_ref) - fb.c * 2.5, rel=1e-13)


def test_direct_force_law_inner_loop(designs):
    fbs, ob = designs
    fb = fbs[40.0]
    ctrl = ObserverDirectForceController(fb, ob, force_gain=0.1, force_integral_time=0.5)
    s = _with_estimate(ctrl, XH, q0=0.3)
    u = ctrl.step(s, Measurement(t=0.0, position=0.41, force=1.0, reference=3.0))
    r = 0.3 + 0.1 * (3.0 - 1.0)  # r0 (the start position) + Kf e, integrator still 0
    xh = _estimator(ob, XH, 0.41)
    assert u == pytest.approx(-fb.L @ xh + fb.lr * r, rel=1e-14)  # (6.10)
    # next sample: the integrator holds Ts Kf / Tif * e_0, the estimate is predicted and corrected
    u1 = ctrl.step(s, Measurement(t=ctrl.Ts, position=0.43, force=1.5, reference=3.0))
    r1 = 0.3 + 0.1 * (3.0 - 1.5) + ctrl.Ts * 0.1 / 0.5 * (3.0 - 1.0)
    xh1 = _estimator(ob, xh, 0.43, u, 1.0)
    assert u1 == pytest.approx(-fb.L @ xh1 + fb.lr * r1, rel=1e-13)


# --- the bumpless switch from compliance to impedance control (Figs C.3, C.7) ----

SWITCH = dict(contact=ContactSpring(k=5.0, lever_arm=0.006), surface=-3.0, x0=[-6.0, 0.0, -6.0, 0.0],
              reference=0.0)


def _switch_run(preset, designs, tau):
    fbs, ob = designs
    ctrl = ObserverImpedanceController(fbs[15.0], ob, switch_time=2.0, bumpless_time_constant=tau)
    run = simulate(preset, ctrl, duration=4.0, **SWITCH)
    k = int(np.searchsorted(run.t, 2.0 - 1e-9))
    assert run.t[k] == pytest.approx(2.0)
    return fbs[15.0], run, k


def test_switch_is_bumpless(preset, designs):
    fb, run, k = _switch_run(preset, designs, tau=0.5)
    du = np.diff(run.u[:-1])
    cF = fb.c * run.force_measured[k]
    assert run.force[k] > 5.0 and cF > 0.05  # in contact: the force term is large
    jump = abs(run.u[k] - run.u[k - 1])
    before = np.abs(du[k - 20:k - 1]).max()
    assert jump < 2 * before + 1e-12  # the switching step is like the steps before it
    after = np.abs(du[k:k + 20]).max()
    assert after < 0.02 * cF  # the offset then decays at cF (1 - exp(-Ts/tau)) a step
    assert after == pytest.approx(cF * (1 - math.exp(-0.005 / 0.5)), rel=0.05)
    # before the switch the law is compliance control
    fbs, ob = designs
    comp = simulate(preset, ObserverComplianceController(fb, ob), duration=2.0, **SWITCH)
    np.testing.assert_allclose(run.u[:k], comp.u[:k], rtol=1e-12, atol=1e-15)


def test_without_bumpless_handling_the_jump_is_c_F(preset, designs):
    fb, run, k = _switch_run(preset, designs, tau=1e-9)  # the offset dies within one period
    du = np.diff(run.u[:-1])
    before = np.abs(du[k - 20:k]).max()
    cF = fb.c * run.force_measured[k + 1]
    assert du[k] == pytest.approx(-cF, rel=0.01)
    assert abs(du[k]) > 1e4 * before


# --- stationary behaviour -----------------------------------------------------------

def test_direct_force_reaches_the_reference(preset, designs):
    fbs, ob = designs
    ctrl = ObserverDirectForceController(fbs[40.0], ob, force_gain=0.1, force_integral_time=0.5)
    run = simulate(preset, ctrl, duration=40.0, reference=3.0, contact=ContactSpring(k=5.0, lever_arm=0.006),
                   surface=1.0)
    assert run.force[-1] == pytest.approx(3.0, abs=1e-6)
    assert run.force.max() < 3.0 + 1e-6  # no overshoot with these gains


def _final_estimate(ctrl, run):
    states, u = replay(ctrl, run)
    np.testing.assert_allclose(u, run.u[:-1], rtol=1e-12, atol=1e-15)
    return states[-1][:4], u[-1]


def test_impedance_with_50N_settles_at_the_equilibrium(preset, designs):
    # Figs 6.4/6.5: a constant 50 N on the arm, K = 40
    fbs, ob = designs
    ctrl = ObserverImpedanceController(fbs[40.0], ob)
    contact = ContactSpring(lever_arm=0.006)
    run = simulate(preset, ctrl, duration=20.0, contact=contact, external_force=50.0)
    eq = observer_loop_equilibrium(preset, ctrl, reference=0.0, lever_arm=0.006, external_force=50.0)
    np.testing.assert_allclose(run.x[-1], eq.x, rtol=1e-9, atol=1e-9)
    xh, u = _final_estimate(ctrl, run)
    np.testing.assert_allclose(xh, eq.xhat, rtol=1e-8, atol=1e-8)
    assert u == pytest.approx(eq.u, rel=1e-8)


def test_direct_force_settles_at_the_equilibrium(preset, designs):
    fbs, ob = designs
    ctrl = ObserverDirectForceController(fbs[40.0], ob, force_gain=0.1, force_integral_time=0.5)
    run = simulate(preset, ctrl, duration=40.0, reference=3.0, contact=ContactSpring(k=5.0, lever_arm=0.006),
                   surface=1.0)
    eq = observer_loop_equilibrium(preset, ctrl, reference=3.0, lever_arm=0.006, k=5.0, xc=1.0)
    assert eq.in_contact and eq.force == pytest.approx(3.0, rel=1e-12)
    np.testing.assert_allclose(run.x[-1], eq.x, rtol=1e-7, atol=1e-7)
    xh, u = _final_estimate(ctrl, run)
    np.testing.assert_allclose(xh, eq.xhat, rtol=1e-6, atol=1e-6)


# --- the observer with the measured force as an input (lever_arm) -----------------

FIG_6_3 = dict(contact=ContactSpring(k=5.0, lever_arm=0.006), surface=-3.0, x0=[-12.0, 0.0, -12.0, 0.0],
               reference=0.0, duration=10.0, torque_limit=0.6)


def _fig_6_3_run(preset, lever_arm):
    """Fig 6.3's contact transient (K = 15, screen at -3) under an observer with the given lever_arm."""
    ob = butterworth_observer(preset, 110, lever_arm=lever_arm)
    ctrl = ObserverImpedanceController(lqr_design(preset, K=15, D=1), ob, torque_limit=0.6)
    run = simulate(preset, ctrl, **FIG_6_3)
    states, u = replay(ctrl, run)
    np.testing.assert_allclose(u, run.u[:-1], rtol=1e-12, atol=1e-15)
    return ctrl, run, states[:, :4] - run.x[:-1]


def test_force_aware_observer_tracks_the_velocity_through_contact(preset):
    """The arm feels g F (lever_arm 0.006 m): an observer fed the measured force through the same
    lever stays on the true velocity through the impact and at rest; the thesis' observer
    (no force input) is exact in free motion but carries a bias from the first contact on."""
    ctrl, run, err = _fig_6_3_run(preset, 0.006)
    _, run0, err0 = _fig_6_3_run(preset, 0.0)
    k_hit = int(np.argmax(run.force[:-1] > 0))
    assert 0 < k_hit == int(np.argmax(run0.force[:-1] > 0))  # free motion is the same in both
    assert np.abs(run.u[:-1]).max() == pytest.approx(0.6)  # the approach saturates the torque
    # free motion: both are exact (no load torque, exact sampled model)
    scale = np.abs(run.x).max()
    assert np.abs(err[:k_hit]).max() < 1e-12 * scale and np.abs(err0[:k_hit]).max() < 1e-12 * scale
    # the force-aware observer: a small error while the force varies within a sample (about
    # 7e-4 rad/s RMS), none at rest
    rms = float(np.sqrt(np.mean(err[:, 1] ** 2)))
    assert rms < 0.01
    assert np.abs(err[-1]).max() < 1e-9
    # the thesis' observer: biased in contact, at rest by its discrete fixed point
    in_contact = run0.force[:-1] > 0
    rms0 = float(np.sqrt(np.mean(err0[in_contact, 1] ** 2)))
    assert rms0 > 0.3 and rms0 > 100 * rms
    eq0 = observer_loop_equilibrium(preset, ObserverImpedanceController(lqr_design(preset, K=15, D=1),
                                                                         butterworth_observer(preset, 110)),
                                    reference=0.0, lever_arm=0.006, k=5.0, xc=-3.0)
    np.testing.assert_allclose(err0[-1], eq0.xhat - eq0.x, rtol=1e-9, atol=1e-12)
    assert abs(err0[-1, 1]) > 0.5  # a fictitious velocity of about 0.53 rad/s while the joint is still


def test_force_aware_observer_is_exact_under_a_constant_external_force(preset, designs):
    """A constant 50 N is held over every sample exactly as the sampled model assumes: the
    estimate stays on the true state throughout, also while the joint moves under the load."""
    fbs, thesis_ob = designs
    kw = dict(duration=3.0, contact=ContactSpring(lever_arm=0.006), external_force=50.0)
    ctrl = ObserverImpedanceController(fbs[40.0], butterworth_observer(preset, 110, lever_arm=0.006))
    run = simulate(preset, ctrl, **kw)
    states, _ = replay(ctrl, run)
    assert np.abs(run.x[:, 1]).max() > 1.0  # it is pushed away (about 7.7 rad/s at the peak)
    assert np.abs(states[:, :4] - run.x[:-1]).max() < 1e-12 * np.abs(run.x).max()
    # the thesis' observer sees the push only through y: errors of rad/s while it moves
    ctrl0 = ObserverImpedanceController(fbs[40.0], thesis_ob)
    run0 = simulate(preset, ctrl0, **kw)
    states0, _ = replay(ctrl0, run0)
    assert np.abs(states0[:, :4] - run0.x[:-1]).max() > 1.0


# --- the controller contract ------------------------------------------------------

# the contract (finite, limited, in place, blind to the truth, both engines, the runtime)
# is checked over every registered law in test_conformance.py



@pytest.mark.parametrize("make, match", [
    (lambda fb, ob: ObserverComplianceController("L", ob), "feedback"),
    (lambda fb, ob: ObserverComplianceController(fb, fb), "observer"),
    (lambda fb, ob: ObserverImpedanceController(fb, ob, force_scaling=-1.0), "force_scaling"),
    (lambda fb, ob: ObserverImpedanceController(fb, ob, bumpless_time_constant=0.0), "bumpless_time_constant"),
    (lambda fb, ob: ObserverImpedanceController(fb, ob, torque_limit=-1.0), "torque_limit"),
    (lambda fb, ob: ObserverDirectForceController(fb, ob, force_gain=0.0), "force_gain"),
    (lambda fb, ob: ObserverDirectForceController(fb, ob, position_limits=(2, 1)), "position_limits"),
])
def test_bad_parameters(designs, make, match):
    fbs, ob = designs
    with pytest.raises(ParameterError, match=match):
        make(fbs[40.0], ob)
