"""Stick-slip friction of the motor (thesis sec. 7.2): analytic cases and a second implementation."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from forcekit import DivergenceError, ParameterError
from forcekit.control import ImpedanceController
from forcekit.models import JointFriction, irb2000_joint1
from forcekit.runtime import SimulatedJoint, run_loop
from forcekit.simulation import simulate

FIG_7_3 = JointFriction(coulomb=0.1, static=0.3)        # Nm, read off Fig 7.3


class OpenLoop:
    """A torque program u(t), held over each 5 ms sample."""

    Ts = 0.005

    def __init__(self, u):
        self.u = u

    def initial_state(self, q, r):
        return np.zeros(1)

    def step(self, state, m):
        t = state[0] * self.Ts
        state[0] += 1
        return float(self.u(t))


def _run(u, duration, friction=FIG_7_3, **kw):
    return simulate(irb2000_joint1(), OpenLoop(u), duration=duration, engine="python",
                    friction=friction, **kw)


def test_below_breakaway_the_joint_does_not_move():
    res = _run(lambda t: 0.29, 1.0)
    assert np.all(res.x == 0.0)


def test_while_slipping_coulomb_friction_is_an_input_offset():
    # u = 0.35 > Fs from rest: the motor breaks away at once and never stops, so the
    # run equals the frictionless plant under u - Fc = 0.25, exactly up to rounding
    res = _run(lambda t: 0.35, 1.0)
    ref = _run(lambda t: 0.25, 1.0, friction=None)
    np.testing.assert_allclose(res.x, ref.x, rtol=0, atol=1e-9 * np.abs(ref.x).max())
    assert np.all(res.x[1:, 1] > 0)


def test_ramp_breaks_away_at_the_static_torque_and_sticks_below_the_coulomb_torque():
    # Fig 7.3's phenomenon: up a slow ramp the joint starts when u exceeds 0.3 Nm; on the
    # way down it gets stuck below 0.1 Nm (it coasts while u - Fc < 0 decelerates it)
    ramp = lambda t: 0.4 * min(t / 5.0, max(0.0, (10.0 - t) / 5.0))  # noqa: E731
    res = _run(ramp, 10.0)
    moving = res.x[:, 1] != 0
    k0 = int(np.argmax(moving))
    k1 = len(moving) - 1 - int(np.argmax(moving[::-1]))
    assert res.u[k0 - 1] > 0.3 and res.u[k0 - 2] <= 0.3       # the first sample past Fs
    assert 0.05 < res.u[k1] < 0.1                              # hysteresis: stuck under Fc
    assert np.all(res.x[k1 + 1:, :2] == res.x[k1 + 1, :2])     # and stays stuck


def _reference(u_of_t, fr: JointFriction, duration, Ts=0.005):
    """A second implementation: solve_ivp per mode with event location (Karnopp)."""
    m = irb2000_joint1()
    A, B = np.asarray(m.A), np.asarray(m.B)
    hold = lambda x, u: -(A[1] @ x) / B[1] - u  # noqa: E731
    x = np.zeros(4)
    stuck, sign = True, 0.0
    out = [x.copy()]
    for k in range(round(duration / Ts)):
        u = u_of_t(k * Ts)
        t, t_end = k * Ts, (k + 1) * Ts
        for _ in range(20):
            if stuck and abs(hold(x, u)) > fr.static:
                stuck, sign = False, -np.sign(hold(x, u))
            if stuck:
                f = lambda t, x: np.array([0.0, 0.0, x[3], A[3] @ x])  # noqa: E731
                ev = lambda t, x: fr.static - abs(hold(x, u))  # noqa: E731
            else:
                f = lambda t, x, s=sign: A @ x + B * (u - fr.coulomb * s)  # noqa: E731
                ev = lambda t, x, s=sign: s * x[1]  # noqa: E731
            ev.terminal, ev.direction = True, -1
            sol = solve_ivp(f, (t, t_end), x, method="DOP853", rtol=1e-12, atol=1e-12, events=ev)
            x = sol.y[:, -1].copy()
            if sol.status != 1:
                break
            t = sol.t[-1]
            if not stuck:
                x[1] = 0.0
                if abs(hold(x, u)) <= fr.static:
                    stuck = True
                else:
                    sign = -np.sign(hold(x, u))
            else:
                stuck, sign = False, -np.sign(hold(x, u))
        out.append(x.copy())
    return np.array(out)


def test_stick_slip_agrees_with_event_located_solve_ivp():
    # a slow sinusoid about zero: break away, slide, stick, reverse, several times
    u = lambda t: 0.45 * np.sin(2 * np.pi * t / 1.5)  # noqa: E731
    res = _run(u, 3.0)
    ref = _reference(u, FIG_7_3, 3.0)
    moving = np.diff(np.sign(res.x[:, 1]) != 0)
    assert np.count_nonzero(moving) >= 4                 # several stick-slip switches
    scale = np.abs(ref).max(axis=0)
    np.testing.assert_allclose(res.x, ref, rtol=0, atol=1e-8 * scale.max())


def test_closed_loop_under_friction_in_the_runtime_equals_the_simulator():
    ctrl = ImpedanceController(K=5.0, D=1.0, Kc=0.02, Ti=2.0, torque_limit=0.6)
    joint = SimulatedJoint(irb2000_joint1(), friction=FIG_7_3)
    rep = run_loop(ctrl, joint, duration=3.0, reference=2.0, clock="simulated")
    ref = simulate(irb2000_joint1(), ctrl, duration=3.0, reference=2.0, engine="python",
                   friction=FIG_7_3)
    np.testing.assert_array_equal(joint.states, ref.x)
    np.testing.assert_array_equal(rep.command[:-1], ref.u[:-1])
    assert rep.completed and np.any(ref.x[1:, 1] == 0)          # the motor sticks on the way


def test_bad_friction_values():
    ctrl = ImpedanceController(K=5.0, D=1.0, Kc=0.02)
    with pytest.raises(ParameterError, match="JointFriction.static"):
        JointFriction(coulomb=0.3, static=0.1)
    with pytest.raises(ParameterError, match="JointFriction.coulomb"):
        JointFriction(coulomb=-0.1)
    with pytest.raises(ParameterError, match="friction"):
        simulate(irb2000_joint1(), ctrl, duration=1.0, engine="python", friction=0.1)
    assert JointFriction(coulomb=0.2).static == 0.2


def test_extra_viscous_friction_is_linear_damping():
    # viscous b adds -b w1 to the torque: equal to a frictionless plant with D1 raised
    fr = JointFriction(coulomb=0.0, static=0.0, viscous=0.002)
    res = _run(lambda t: 0.2, 0.5, friction=fr)
    m = irb2000_joint1()
    A = np.array(m.A)
    A[1, 1] -= m.B[1] * 0.002
    x, out = np.zeros(4), [np.zeros(4)]
    from scipy.linalg import expm
    M = np.zeros((5, 5))
    M[:4, :4], M[:4, 4] = A, m.B
    T = expm(M * 0.005)
    for _ in range(100):
        x = T[:4, :4] @ x + T[:4, 4] * 0.2
        out.append(x)
    np.testing.assert_allclose(res.x, np.array(out), rtol=0, atol=1e-9)


def test_chattering_is_an_error_not_a_hang():
    # a torque right at the breakaway level, flipping sign every sample, with no Coulomb
    # sliding torque to stop on: the stepper either resolves it or says so
    fr = JointFriction(coulomb=0.0, static=1e-12)
    try:
        res = _run(lambda t: 1e-12 * (-1) ** int(t / 0.005), 0.1, friction=fr)
    except DivergenceError as exc:
        assert "chattering" in str(exc)
    else:
        assert np.all(np.isfinite(res.x))


_SCENARIO = """
[scenario]
name = "stuck"
title = "PI impedance against stiction"
source = "test"
duration = 2.0

[model]
preset = "irb2000_joint1"

[friction]
coulomb = 0.1
static = 0.3

[reference]
value = 2.0

[controller]
type = "impedance"
K = 5.0
D = 1.0
Kc = 0.02
Ti = 2.0
torque_limit = 0.6
"""


def test_scenario_files_take_a_friction_table(tmp_path):
    from forcekit import ScenarioError
    from forcekit.studies import load_scenario

    path = tmp_path / "stuck.toml"
    path.write_text(_SCENARIO)
    sc = load_scenario(path)
    assert sc.friction == FIG_7_3
    out = sc.run()
    spec = sc.runs[0]
    ref = simulate(sc.model, spec.controller, duration=2.0, reference=2.0, engine="python",
                   friction=FIG_7_3)
    np.testing.assert_allclose(out.runs[0].result.x, ref.x, rtol=0, atol=1e-9 * np.abs(ref.x).max())
    path.write_text(_SCENARIO.replace("static = 0.3", "static = 0.05"))
    with pytest.raises(ScenarioError, match="friction"):
        load_scenario(path)
    path.write_text(_SCENARIO.replace("static = 0.3", "stribeck = 0.3"))
    with pytest.raises(ScenarioError, match="friction.stribeck"):
        load_scenario(path)


@pytest.mark.parametrize("name", ["fig5.4", "fig6.4", "fig6.7", "fig6.9"])
def test_compiled_engine_agrees_with_the_python_one_under_friction(name):
    from forcekit.studies import load_scenario

    sc = load_scenario(name)
    spec = sc.runs[0]
    kw = dict(duration=min(spec.duration, 20.0), reference=spec.reference, contact=spec.contact,
              surface=spec.surface, external_force=spec.external_force, x0=sc.x0, dt=sc.dt,
              friction=FIG_7_3)
    fast = simulate(sc.model, spec.controller, **kw)
    slow = simulate(sc.model, spec.controller, engine="python", **kw)
    scale = max(1.0, np.abs(slow.x).max())
    np.testing.assert_allclose(fast.x, slow.x, rtol=0, atol=1e-9 * scale)
    np.testing.assert_allclose(fast.u[:-1], slow.u[:-1], rtol=0, atol=1e-9)
    assert fast.events.shape == slow.events.shape
    # the same stick phases: the motor moves (|w1| > 1e-10 rad/s) at exactly the same
    # samples.  Below that, "stuck" and "creeping" (u a hair above Fc, w1 decaying towards
    # 0 without crossing it) differ between the engines by rounding alone.
    assert np.any(slow.x[1:, 1] == 0)
    np.testing.assert_array_equal(np.abs(fast.x[:, 1]) > 1e-10, np.abs(slow.x[:, 1]) > 1e-10)
