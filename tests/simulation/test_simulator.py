"""The sampled-data simulator against independent routes.

* exact propagation vs ``scipy.integrate.solve_ivp`` with event location, on the
  same sampled-data loop (contact switches inside a sample included);
* the compiled engine vs the plain Python engine;
* convergence of the sampled loop to the continuous-time controller as Ts -> 0.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from forcekit import DivergenceError, ParameterError, SamplingError
from forcekit.control import DirectForceController, ImpedanceController
from forcekit.control import SignalLayout, put_joint, put_time, put_true_state
from forcekit.models import ContactSpring, ForceSensor, PositionSensor
from forcekit.signals import Sinusoid
from forcekit.simulation import simulate

PI = dict(Kc=0.02, Ti=2.0, torque_limit=0.6)


def ivp_sampled_loop(model, controller, contact, xc, xr, duration, x0=None):
    """The same ZOH loop, the plant integrated by solve_ivp with contact events."""
    A, B, Bl = model.A, model.B, model.B_load
    k, c, g = contact.k, contact.damping, contact.lever_arm

    def guard(x):
        pen = x[2] - xc
        return min(pen, pen + (c / k) * x[3])

    def rhs(t, x, u, mode):
        f = k * (x[2] - xc) + c * x[3] if mode else 0.0
        return A @ x + B * u + Bl * g * f

    Ts = controller.Ts
    n = round(duration / Ts)
    x = np.zeros(4) if x0 is None else np.array(x0, float)
    state = controller.initial_state(x[0], xr)
    X, events = [x.copy()], []
    m = np.empty(SignalLayout(1).size)
    for kk in range(n):
        t0, t1 = kk * Ts, (kk + 1) * Ts
        F = float(contact.force(x[2], x[3], xc))
        put_time(m, t0)
        put_joint(m, 1, 0, x[0], F, xr)
        put_true_state(m, 1, 0, x, controller.uses_true_state)
        u = controller.step(state, m)
        t = t0
        while t < t1 - 1e-15:
            mode = guard(x) > 0
            ev = lambda t, x, u=u, mode=mode: guard(x)  # noqa: E731
            ev.terminal, ev.direction = True, 0
            sol = solve_ivp(rhs, (t, t1), x, args=(u, mode), method="DOP853",
                            rtol=1e-12, atol=1e-12, events=ev)
            x = sol.y[:, -1]
            if sol.status == 1 and sol.t[-1] < t1 - 1e-12:
                events.append(sol.t[-1])
                t = sol.t[-1]
                # nudge past the switch so the new mode is seen
                x = x + 1e-13 * rhs(t, x, u, not mode)
            else:
                t = t1
        X.append(x.copy())
    return np.array(X), np.array(events)


def rel_error(a, b):
    scale = np.max(np.abs(b), axis=0)
    return np.max(np.abs(a - b) / scale)


@pytest.mark.parametrize("damping", [0.0, 0.5])
def test_exact_propagation_matches_solve_ivp(preset, damping):
    contact = ContactSpring(k=5.0, damping=damping, lever_arm=0.014)
    ctrl = ImpedanceController(K=5.0, D=1.0, **PI)
    res = simulate(preset, ctrl, duration=1.5, reference=10.0, contact=contact, surface=7.0)
    X, ev = ivp_sampled_loop(preset, ctrl, contact, 7.0, 10.0, 1.5)
    assert rel_error(res.x, X) < 1e-6
    # the switch lies inside a sample, not on the grid, and both routes agree on it
    assert len(res.events) == len(ev) >= 1
    assert np.allclose(res.events[:, 0], ev, atol=1e-9)
    phase = (res.events[0, 0] / ctrl.Ts) % 1.0
    assert 1e-3 < phase < 1 - 1e-3


def test_contact_and_release_inside_samples_match_solve_ivp(preset):
    # a P impedance law with little damping bounces: several switches
    contact = ContactSpring(k=50.0, lever_arm=0.05)
    ctrl = ImpedanceController(K=5.0, D=0.05, Kc=0.05, torque_limit=2.0)
    res = simulate(preset, ctrl, duration=1.0, reference=8.0, contact=contact, surface=7.0)
    X, ev = ivp_sampled_loop(preset, ctrl, contact, 7.0, 8.0, 1.0)
    assert len(res.events) >= 3
    assert set(res.events[:, 1]) == {0.0, 1.0}
    assert np.allclose(res.events[:, 0], ev, atol=1e-9)
    assert rel_error(res.x, X) < 1e-6


def test_compiled_and_python_engines_agree(preset):
    contact = ContactSpring(k=5.0, damping=0.2, lever_arm=0.014)
    surface = Sinusoid(mean=7.0, amplitude=0.3, period=2.0, start=1.0)
    sensors = dict(position_sensor=PositionSensor(noise_std=1e-3, resolution=1e-4, ripple=((2, 0.002, 0.3),)),
                   force_sensor=ForceSensor(noise_std=0.05, time_constant=0.02, resolution=0.01))
    for ctrl, ref in [(ImpedanceController(K=5.0, D=1.0, **PI), 10.0),
                      (DirectForceController(force_gain=0.2, force_integral_time=0.1, position_gain=1.0,
                                             velocity_gain=0.05, torque_limit=0.6), 4.0)]:
        kw = dict(duration=3.0, reference=ref, contact=contact, surface=surface, dt=0.001, **sensors)
        a = simulate(preset, ctrl, engine="compiled", **kw)
        b = simulate(preset, ctrl, engine="python", **kw)
        assert rel_error(a.x, b.x) < 1e-9
        np.testing.assert_allclose(a.force_measured, b.force_measured, atol=1e-9)
        np.testing.assert_allclose(a.events, b.events, atol=1e-9)


def test_substeps_do_not_change_exact_propagation(preset, screen):
    ctrl = ImpedanceController(K=5.0, D=1.0, **PI)
    kw = dict(duration=2.0, reference=10.0, contact=screen, surface=7.0)
    a = simulate(preset, ctrl, **kw)
    b = simulate(preset, ctrl, dt=ctrl.Ts / 5, **kw)
    assert rel_error(a.x, b.x) < 1e-9


def continuous_pi_impedance(model, contact, K, D, Kc, Ti, xr, xc, t_eval):
    """Continuous-time PI impedance law with true velocity: the analysis loop of (5.9)."""
    A, B, Bl = model.A, model.B, model.B_load

    def rhs(t, z):
        x, x5 = z[:4], z[4]
        F = float(contact.force(x[2], x[3], xc))
        yi = K * (xr - x[0]) - D * x[1] - F
        u = Kc * (yi + x5 / Ti)
        return np.append(A @ x + B * u + Bl * contact.lever_arm * F, yi)

    sol = solve_ivp(rhs, (0, t_eval[-1]), np.zeros(5), t_eval=t_eval, method="LSODA",
                    rtol=1e-10, atol=1e-10)
    return sol.y[:4].T


def test_sampled_loop_converges_to_continuous_controller(preset, screen):
    t_end = 3.0
    errors = []
    for Ts in (0.004, 0.002, 0.001, 0.0005):
        ctrl = ImpedanceController(K=5.0, D=1.0, Kc=0.02, Ti=2.0, Ts=Ts, velocity="true")
        res = simulate(preset, ctrl, duration=t_end, reference=10.0, contact=screen, surface=7.0)
        ref = continuous_pi_impedance(preset, screen, 5.0, 1.0, 0.02, 2.0, 10.0, 7.0, res.t)
        errors.append(np.max(np.abs(res.x[:, 2] - ref[:, 2])))
        v_max = np.max(np.abs(ref[:, 3]))
    errors = np.array(errors)
    # zero-order hold: first order in Ts, the error halves with Ts
    assert np.all(np.diff(errors) < 0)
    assert np.all((errors[:-1] / errors[1:] > 1.6) & (errors[:-1] / errors[1:] < 2.5))
    # the hold delays the command by Ts/2 on average: the error stays below v_max Ts/2
    assert errors[-1] < v_max * 0.0005 / 2


def test_fig54_stationary_point(preset, screen):
    # thesis eqs. (5.5)-(5.6): K = 5, k = 5, xr = 10, xc = 7 -> 8.5 rad, 7.5 N;
    # K = 1 -> 7.5 rad, 2.5 N
    for K, D, x_inf, F_inf in [(5, 1, 8.5, 7.5), (1, 1, 7.5, 2.5), (1, 0.5, 7.5, 2.5)]:
        ctrl = ImpedanceController(K=K, D=D, **PI)
        f = simulate(preset, ctrl, duration=20.0, reference=10.0, contact=screen, surface=7.0).final()
        assert f["x3"] == pytest.approx(x_inf, rel=0.005)
        assert f["force"] == pytest.approx(F_inf, rel=0.01)


def test_analysis_model_reaches_exact_equilibrium(preset):
    # a measuring-only spring: the plant does not feel the contact (5.8)/(5.9): the
    # equilibrium is exactly (5.6)
    ctrl = ImpedanceController(K=5, D=1, **PI)
    f = simulate(preset, ctrl, duration=30.0, reference=10.0,
                 contact=ContactSpring.measuring_only(k=5.0), surface=7.0).final()
    assert f["x3"] == pytest.approx(8.5, rel=1e-6)
    assert f["force"] == pytest.approx(7.5, rel=1e-5)


def test_free_motion_without_contact(preset):
    ctrl = ImpedanceController(K=5, D=1, **PI)
    res = simulate(preset, ctrl, duration=20.0, reference=2.0)
    assert np.all(res.force == 0) and res.events.shape == (0, 2)
    assert res.final()["x3"] == pytest.approx(2.0, rel=1e-4)


# --- bad input ------------------------------------------------------------

def test_period_not_multiple_of_step(preset):
    with pytest.raises(SamplingError, match="not a whole multiple"):
        simulate(preset, ImpedanceController(K=1, D=1), duration=1.0, dt=0.003)


@pytest.mark.parametrize("Ts", [0.0, -0.005, math.nan])
def test_nonpositive_period(Ts):
    with pytest.raises(ParameterError, match="Ts"):
        ImpedanceController(K=1, D=1, Ts=Ts)


@pytest.mark.parametrize("duration", [0.0, -1.0, math.inf, math.nan])
def test_bad_duration(preset, duration):
    with pytest.raises(SamplingError, match="duration"):
        simulate(preset, ImpedanceController(K=1, D=1), duration=duration)


@pytest.mark.parametrize("k", [-5.0, math.nan, 0.0])
def test_bad_stiffness(k):
    with pytest.raises(ParameterError, match=r"ContactSpring\.k"):
        ContactSpring(k=k)


def test_unstable_configuration_raises_named_error(preset, screen):
    # a P law far too stiff for the flexible joint: the closed loop is unstable
    ctrl = ImpedanceController(K=5, D=1, Kc=100.0)
    with pytest.raises(DivergenceError, match="diverged") as info:
        simulate(preset, ctrl, duration=5.0, reference=10.0, contact=screen, surface=7.0)
    assert 0 < info.value.time < 5.0


def test_true_state_needs_permission(preset):
    ctrl = ImpedanceController(K=1, D=1, velocity="true")
    with pytest.raises(ParameterError, match="allow_true_state"):
        simulate(preset, ctrl, duration=1.0, allow_true_state=False)


def test_controller_sees_nan_instead_of_true_state(preset):
    seen = []

    class Spy:
        Ts = 0.005

        def initial_state(self, q0, r0):
            return np.zeros(1)

        def step(self, state, m):
            seen.append(m[SignalLayout(1).true_state].copy())
            return 0.0

    simulate(preset, Spy(), duration=0.02, engine="python")
    assert np.all(np.isnan(np.array(seen)))


def test_bad_initial_state(preset):
    with pytest.raises(ParameterError, match="x0"):
        simulate(preset, ImpedanceController(K=1, D=1), duration=1.0, x0=[0, 0, math.nan, 0])


def test_custom_sensor_plugs_into_python_engine(preset, screen):
    class Biased:
        """A force sensor with a constant offset (N)."""

        def start(self, Ts, n):
            class S:
                def measure(self, value, k):
                    return value + 1.0
            return S()

    ctrl = ImpedanceController(K=5.0, D=1.0, **PI)
    kw = dict(duration=20.0, reference=10.0, contact=ContactSpring.measuring_only(k=5.0), surface=7.0)
    res = simulate(preset, ctrl, force_sensor=Biased(), engine="python", **kw)
    np.testing.assert_allclose(res.force_measured - res.force, 1.0)
    # the PI law zeroes K (xr - x1) - F_meas: the true force drops by K/(K+k) N
    assert res.final()["force"] == pytest.approx(7.5 - 5.0 / 10.0 * 1.0 * 1.0, rel=1e-4)
    with pytest.raises(ParameterError, match="engine='python'"):
        simulate(preset, ctrl, force_sensor=Biased(), **kw)


def test_external_push_deflects_by_servo_and_joint_compliance(preset):
    # PD position control, a constant push F through the lever g, no surface:
    # at rest u = g F, so x1 = xr - g F / Kp and the joint spring adds g F / k_joint
    from forcekit.control import ComplianceController

    g, F, Kp = 0.014, 50.0, 0.2
    ctrl = ComplianceController(K=Kp, D=0.02)
    res = simulate(preset, ctrl, duration=20.0, reference=0.0, contact=ContactSpring(lever_arm=g),
                   external_force=F)
    k_joint = -preset.theta[0] / preset.theta[3]
    assert res.final()["x3"] == pytest.approx(-g * F * (1 / Kp + 1 / k_joint), rel=1e-6)
    assert np.all(res.force_measured == F)
    with pytest.raises(ParameterError, match="external_force"):
        simulate(preset, ctrl, duration=1.0, external_force=F)
