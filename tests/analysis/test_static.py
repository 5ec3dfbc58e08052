"""Stationary points of the observer-based loops vs long simulations and thesis eq. (5.6)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import signal

from forcekit import ParameterError
from forcekit.analysis import observer_loop_equilibrium
from forcekit.control import (
    ImpedanceController,
    ObserverComplianceController,
    ObserverDirectForceController,
    ObserverImpedanceController,
    butterworth_observer,
    impedance_equilibrium,
    lqr_design,
)
from forcekit.models import ContactSpring
from forcekit.simulation import replay, simulate


@pytest.fixture(scope="module")
def ob(preset):
    return butterworth_observer(preset, 110)


def _impedance_fig_6_3(preset, ob):
    # Fig 6.3: K = 15, screen k = 5 at xc = -3, xr = 0
    return ObserverImpedanceController(lqr_design(preset, K=15, D=1), ob)


CASES = {
    "impedance-contact": dict(law="impedance", K=15, reference=0.0, k=5.0, xc=-3.0, external_force=0.0,
                              x0=[-6.0, 0.0, -6.0, 0.0], duration=20.0),
    "impedance-50N": dict(law="impedance", K=40, reference=0.0, k=None, xc=None, external_force=50.0,
                          x0=None, duration=20.0),
    "compliance-50N": dict(law="compliance", K=5, reference=0.0, k=None, xc=None, external_force=50.0,
                           x0=None, duration=20.0),
    "compliance-contact": dict(law="compliance", K=5, reference=0.0, k=5.0, xc=-3.0, external_force=0.0,
                               x0=[-6.0, 0.0, -6.0, 0.0], duration=30.0),
    "direct-force": dict(law="force", K=40, reference=3.0, k=5.0, xc=1.0, external_force=0.0,
                         x0=None, duration=40.0),
}


def _controller(preset, ob, law, K):
    fb = lqr_design(preset, K=K, D=1)
    if law == "impedance":
        return ObserverImpedanceController(fb, ob)
    if law == "compliance":
        return ObserverComplianceController(fb, ob)
    return ObserverDirectForceController(fb, ob, force_gain=0.1, force_integral_time=0.5)


@pytest.mark.parametrize("lever_arm", [0.0, 0.006])
@pytest.mark.parametrize("name", list(CASES))
def test_equilibrium_is_where_long_simulations_end(preset, ob, name, lever_arm):
    c = CASES[name]  # with lever_arm = 0 an external force reaches only the force sensor
    ctrl = _controller(preset, ob, c["law"], c["K"])
    contact = ContactSpring(k=c["k"] or 5.0, lever_arm=lever_arm)
    surface = c["xc"] if c["xc"] is not None else np.inf
    run = simulate(preset, ctrl, duration=c["duration"], reference=c["reference"], contact=contact,
                   surface=surface, x0=c["x0"], external_force=c["external_force"])
    eq = observer_loop_equilibrium(preset, ctrl, reference=c["reference"], lever_arm=lever_arm, k=c["k"],
                                   xc=c["xc"], external_force=c["external_force"])
    scale = max(1.0, np.abs(eq.x).max())
    np.testing.assert_allclose(run.x[-1], eq.x, rtol=0, atol=1e-6 * scale)
    assert run.force[-1] == pytest.approx(eq.force, rel=1e-6, abs=1e-6)
    states, u = replay(ctrl, run)
    np.testing.assert_allclose(states[-1][:4], eq.xhat, rtol=0, atol=1e-5 * scale)
    assert u[-1] == pytest.approx(eq.u, rel=1e-5, abs=1e-9)
    assert eq.in_contact == (c["k"] is not None)


def test_without_load_torque_the_impedance_equilibrium_is_5_6(preset, ob):
    """Sec. 6.3: K = 15, k = 5, xc = -3, xr = 0 -> x_inf = -0.75 rad, F_inf = 11.25 N."""
    ctrl = _impedance_fig_6_3(preset, ob)
    eq = observer_loop_equilibrium(preset, ctrl, reference=0.0, lever_arm=0.0, k=5.0, xc=-3.0)
    assert eq.x[2] == pytest.approx(-0.75, rel=1e-12)
    assert eq.force == pytest.approx(11.25, rel=1e-12)
    assert (eq.x[2], eq.force) == pytest.approx(impedance_equilibrium(15, 5, 0, -3), rel=1e-12)
    # the plant does not feel the contact: no spring deflection, an unbiased observer
    assert eq.x[0] == pytest.approx(eq.x[2], abs=1e-12)
    np.testing.assert_allclose(eq.xhat, eq.x, atol=1e-12)
    assert eq.u == pytest.approx(0.0, abs=1e-12)
    # the chapter-5 impedance law, simulated, rests at the same point
    run = simulate(preset, ImpedanceController(K=15.0, D=1.0, Kc=0.02, Ti=2.0), duration=60.0,
                   contact=ContactSpring.measuring_only(k=5.0), surface=-3.0,
                   x0=[-6.0, 0.0, -6.0, 0.0])
    assert run.x[-1, 2] == pytest.approx(-0.75, abs=1e-6)


def _discrete_bias(model, ob, g, F):
    """x - xhat at rest, from the implemented observer's own fixed point.

    The plant at rest is also at rest sampled: x = Phi x + Gu u + Gl F with Gl the ZOH of
    g B_load.  The current estimator at rest: xhat = (I - Kc C)(Phi xhat + Gu u + Gf F) + Kc C x.
    Subtracting, e = x - xhat obeys e = (I - Kc C)(Phi e + (Gl - Gf) F), so
    e = (I - (I - Kc C) Phi)^-1 (I - Kc C) (Gl - Gf) F.
    """
    A, Bl, C = model.A, model.B_load, model.C
    _, Gl, *_ = signal.cont2discrete((A, (g * Bl).reshape(4, 1), np.eye(4), np.zeros((4, 1))), ob.Ts,
                                     method="zoh")
    IKC = np.eye(4) - np.outer(ob.Kc, C)
    return np.linalg.solve(np.eye(4) - IKC @ ob.Phi, IKC @ (Gl[:, 0] - ob.Gf) * F)


def test_with_load_torque_the_equilibrium_leaves_5_6(preset, ob):
    """With lever_arm > 0 the contact force also pushes the arm (torque g F).  Two things
    then move the rest point away from (5.6):

    * the motor must hold the load, so the joint spring deflects (x1 != x3) and u != 0;
    * the thesis' observer (6.3) has no load torque, so its estimate is biased -- at rest
      by the fixed point of its discrete implementation (see ``_discrete_bias``) -- and the
      law acts on that biased estimate.
    """
    g = 0.006
    ctrl = _impedance_fig_6_3(preset, ob)
    eq = observer_loop_equilibrium(preset, ctrl, reference=0.0, lever_arm=g, k=5.0, xc=-3.0)
    assert eq.in_contact
    x_56, F_56 = impedance_equilibrium(15, 5, 0, -3)
    assert abs(eq.x[2] - x_56) > 0.1 and abs(eq.force - F_56) > 1.0  # about -1.16 rad and 9.19 N
    A, B, Bl = preset.A, preset.B, preset.B_load
    F = eq.force
    assert F == pytest.approx(5.0 * (eq.x[2] + 3.0), rel=1e-12)
    # the plant at rest: A x + B u + Bl g F = 0, the spring holding the load
    np.testing.assert_allclose(A @ eq.x + B * eq.u + Bl * g * F, 0.0, atol=1e-9)
    assert eq.x[0] - eq.x[2] == pytest.approx(-Bl[3] * g * F / A[3, 0], rel=1e-9)
    assert eq.u == pytest.approx(g * F * (-A[1, 0] / A[3, 0]) * (-Bl[3]) / B[1], rel=1e-9)
    # the observer's bias, and its fictitious velocity while the joint is at rest
    bias = _discrete_bias(preset, ob, g, F)
    np.testing.assert_allclose(eq.x - eq.xhat, bias, rtol=1e-9, atol=1e-12)
    assert abs(eq.xhat[1]) > 0.5 and abs(eq.x[1]) < 1e-12  # about 0.53 rad/s
    # with a true state (no bias), u = -L (x - x_ref) - c F would hold; it does not here
    L, c = ctrl.feedback.L, ctrl.c
    x_ref = np.array([0.0, 0.0, 0.0, 0.0])
    assert eq.u == pytest.approx(-L @ (eq.xhat - x_ref) - c * F, rel=1e-9)
    assert abs(eq.u - (-L @ (eq.x - x_ref) - c * F)) > 1e-3


def test_discrete_bias_tends_to_the_continuous_one(preset):
    """As Ts -> 0 the implemented observer's bias approaches that of the ODE (6.3),
    -(A - Ko C)^-1 Bl g F, with an O(Ts) difference (13 % at the thesis' 5 ms)."""
    g = 0.006
    fb = lqr_design(preset, K=15, D=1)
    gaps = []
    for Ts in (1e-4, 1e-5):
        o = butterworth_observer(preset, 110, Ts=Ts)
        eq = observer_loop_equilibrium(preset, ObserverImpedanceController(fb, o), reference=0.0, lever_arm=g,
                                       k=5.0, xc=-3.0)
        np.testing.assert_allclose(eq.x - eq.xhat, _discrete_bias(preset, o, g, eq.force), rtol=1e-8, atol=1e-12)
        continuous = -np.linalg.solve(preset.A - np.outer(o.Ko, preset.C), preset.B_load * g * eq.force)
        gaps.append(np.abs(eq.x - eq.xhat - continuous).max() / np.abs(continuous).max())
    assert gaps[0] < 1e-2
    assert gaps[0] / gaps[1] == pytest.approx(10.0, rel=0.05)  # first order in Ts


@pytest.mark.parametrize("name", list(CASES))
def test_force_aware_observer_is_unbiased_at_rest(preset, name):
    """An observer fed the measured force through the plant's own lever arm (lever_arm = g):
    Gf is then the plant's Gl and the fixed point has no bias -- the estimate is the state."""
    g = 0.006
    c = CASES[name]
    obf = butterworth_observer(preset, 110, lever_arm=g)
    ctrl = _controller(preset, obf, c["law"], c["K"])
    eq = observer_loop_equilibrium(preset, ctrl, reference=c["reference"], lever_arm=g, k=c["k"], xc=c["xc"],
                                   external_force=c["external_force"])
    assert abs(eq.force) > 1.0  # a real load on the arm
    np.testing.assert_allclose(eq.xhat, eq.x, rtol=0, atol=1e-9)
    np.testing.assert_allclose(_discrete_bias(preset, obf, g, eq.force), 0.0, atol=1e-12)
    if c["law"] == "impedance":  # the law acts on the true state: (6.8) with x
        assert eq.u == pytest.approx(-ctrl.feedback.L @ eq.x - ctrl.c * eq.force, rel=1e-9)
    # and a long simulation ends there, the estimate on the true state
    surface = c["xc"] if c["xc"] is not None else np.inf
    run = simulate(preset, ctrl, duration=c["duration"], reference=c["reference"],
                   contact=ContactSpring(k=c["k"] or 5.0, lever_arm=g), surface=surface, x0=c["x0"],
                   external_force=c["external_force"])
    scale = max(1.0, np.abs(eq.x).max())
    np.testing.assert_allclose(run.x[-1], eq.x, rtol=0, atol=1e-6 * scale)
    states, _ = replay(ctrl, run)
    np.testing.assert_allclose(states[-1][:4], run.x[-2], rtol=0, atol=1e-9)


def test_reference_before_the_surface_is_flagged(preset, ob):
    ctrl = _impedance_fig_6_3(preset, ob)
    eq = observer_loop_equilibrium(preset, ctrl, reference=-5.0, lever_arm=0.0, k=5.0, xc=-3.0)
    assert not eq.in_contact  # the contact-cell solution lies outside the contact cell
    free = observer_loop_equilibrium(preset, ctrl, reference=-5.0, lever_arm=0.0)
    assert free.x[2] == pytest.approx(-5.0, rel=1e-12) and free.force == 0.0


def test_bad_arguments(preset, ob):
    fb = lqr_design(preset, K=40, D=1)
    with pytest.raises(ParameterError, match="xc is None"):
        observer_loop_equilibrium(preset, ObserverImpedanceController(fb, ob), reference=0.0, k=5.0)
    with pytest.raises(ParameterError, match="direct force control has no rest point without a surface"):
        observer_loop_equilibrium(preset, ObserverDirectForceController(fb, ob), reference=3.0)


def test_a_law_without_observer_is_refused(preset):
    with pytest.raises(ParameterError, match="ImpedanceController: expected an observer-based law"):
        observer_loop_equilibrium(preset, ImpedanceController(K=1.0, D=1.0), reference=0.0)
