"""The compiled and the Python engine run one hybrid semantics (guards, modes, sensors, events).

A property test drives both engines over random worlds and requires agreement to
1e-9; three regression tests pin the drifts the engines once had: the rounding
of quantised positions at exact half steps, the chatter limit, and the root
finder that locates the switches.
"""

from __future__ import annotations

import types

import numpy as np
import pytest
from hypothesis import HealthCheck, given, seed, settings
from hypothesis import strategies as st

from forcekit import DivergenceError
from forcekit.control import ComplianceController, ImpedanceController
from forcekit.models import ContactSpring, ForceSensor, JointFriction, PositionSensor, irb2000_joint1
from forcekit.simulation import simulate
from forcekit.simulation._hybrid import CHATTER_LIMIT

TOL = 1e-9
MODEL = irb2000_joint1()


def _both(model, controller, **world):
    """Run both engines; a DivergenceError is an outcome too (its time compared)."""
    out = []
    for engine in ("compiled", "python"):
        try:
            out.append(simulate(model, controller, engine=engine, **world))
        except DivergenceError as exc:
            out.append(exc)
    return out


def _assert_agree(a, b):
    if isinstance(a, DivergenceError) or isinstance(b, DivergenceError):
        assert type(a) is type(b), (a, b)
        assert abs(a.time - b.time) <= TOL, (a.time, b.time)
        return
    for name in ("x", "u", "force", "position_measured", "force_measured"):
        va, vb = getattr(a, name), getattr(b, name)
        scale = max(1.0, float(np.nanmax(np.abs(va))))
        np.testing.assert_allclose(va, vb, rtol=0, atol=TOL * scale, err_msg=name)
    assert a.events.shape == b.events.shape
    np.testing.assert_allclose(a.events, b.events, rtol=0, atol=TOL)


@st.composite
def worlds(draw):
    Ts = 0.005
    res = draw(st.sampled_from([0.0, 1e-3, 2.0**-10]))
    half_steps = draw(st.integers(-3, 3))
    # start on an exact half step of the position quantiser (where rounding rules differ)
    q0 = (half_steps + 0.5) * res if res else draw(st.floats(-0.01, 0.01))
    ripple = draw(st.sampled_from([(), ((2, 2e-4, 0.3),), ((1, 1e-4, 0.0), (2, 3e-4, 1.1))]))
    q_noise = draw(st.sampled_from([0.0, 1e-4]))
    position_sensor = PositionSensor(noise_std=q_noise, resolution=res, ripple=ripple,
                                     seed=draw(st.integers(0, 5)))
    force_sensor = ForceSensor(noise_std=draw(st.sampled_from([0.0, 0.05])),
                               time_constant=draw(st.sampled_from([0.0, 0.02])),
                               resolution=draw(st.sampled_from([0.0, 0.01])),
                               seed=draw(st.integers(0, 5)))
    contact = ContactSpring(k=draw(st.floats(1.0, 500.0)), damping=draw(st.sampled_from([0.0, 0.5, 5.0])),
                            lever_arm=draw(st.sampled_from([0.0, 0.006, 0.02])))
    xc0 = draw(st.floats(0.0, 0.05))
    speed = draw(st.sampled_from([0.0, 0.05, -0.05]))       # a moving surface (rad/s)
    duration = 0.4
    surface = ((0.0, duration), (xc0, xc0 + speed * duration)) if speed else xc0
    friction = draw(st.sampled_from([None, JointFriction(0.1, 0.3), JointFriction(0.05, 0.05, 0.01)]))
    fext = draw(st.sampled_from([0.0, 2.0, ((0.0, 0.2, 0.2001, duration), (0.0, 0.0, 3.0, 3.0))]))
    if draw(st.booleans()):
        controller = ImpedanceController(K=draw(st.floats(1.0, 10.0)), D=draw(st.floats(0.2, 3.0)),
                                         Kc=0.02, Ti=2.0, Ts=Ts, torque_limit=0.6)
    else:
        controller = ComplianceController(K=draw(st.floats(0.5, 5.0)), D=draw(st.floats(0.05, 1.0)), Ts=Ts,
                                          torque_limit=0.6)
    world = dict(duration=duration, reference=draw(st.sampled_from([0.05, 0.2, 2.0])),
                 contact=contact, surface=surface, x0=[q0, 0.0, q0, 0.0],
                 position_sensor=position_sensor, force_sensor=force_sensor, external_force=fext,
                 friction=friction, dt=draw(st.sampled_from([None, Ts / 2])))
    return controller, world


@seed(20240610)
@settings(max_examples=30, deadline=None, derandomize=False, database=None,
          suppress_health_check=[HealthCheck.too_slow])
@given(worlds())
def test_engines_agree_on_random_worlds(case):
    controller, world = case
    compiled, python = _both(MODEL, controller, **world)
    _assert_agree(compiled, python)


# --- regressions of the drifts ----------------------------------------------------

@pytest.mark.parametrize("res", [1e-3, 2.0**-10])
def test_a_position_on_an_exact_half_step_rounds_up_in_both_engines(res):
    # drift (a): the Python engine rounded half to even (np.round) and measured 0 where
    # the compiled one measured one step; both now round half up
    sensor = PositionSensor(resolution=res)
    ctrl = ComplianceController(K=1.0, D=0.1)
    runs = _both(MODEL, ctrl, duration=0.01, x0=[0.5 * res, 0.0, 0.5 * res, 0.0],
                 position_sensor=sensor)
    for run in runs:
        assert run.position_measured[0] == res
    assert sensor.measure(0.5 * res) == res
    assert sensor.measure(2.5 * res) == 3 * res       # half to even would give 2 steps


class _SlidingArm:
    """A plant that slides along the surface: free, the arm moves in; in contact, out.

    x3' = x4 (x4 = 1 rad/s held) when free; the contact's load (B_load on x3' itself,
    lever arm 2, damping 1) makes x3' = x4 - 2 (k pen + x4) < 0 in contact, so the
    mode switches back at once after every switch: the Zeno chattering of a
    sliding mode, which both engines must give up on at the same switch count.
    """

    A = np.array([[0.0, 1.0, 0.0, 0.0], [0.0, -1.0, 0.0, 0.0],
                  [0.0, 0.0, 0.0, 1.0], [0.0, 0.0, 0.0, 0.0]])
    B = np.array([0.0, 1.0, 0.0, 0.0])
    B_load = np.array([0.0, 0.0, -1.0, 0.0])


def test_the_chatter_limit_is_the_same_in_both_engines():
    # drift (b): the compiled contact path gave up after 8 switches in a step (at the
    # last switch's time), the Python engine and the friction path after 64 (at the
    # step); now one limit, one report: the step where it chattered
    compiled, python = _both(_SlidingArm(), ComplianceController(K=1.0, D=0.1), duration=0.02,
                             contact=ContactSpring(k=5.0, damping=1.0, lever_arm=2.0), surface=0.0,
                             x0=[0.0, 0.0, -0.001, 1.0])
    assert isinstance(compiled, DivergenceError) and isinstance(python, DivergenceError)
    assert "chattering" in str(compiled) and "chattering" in str(python)
    assert compiled.time == python.time == 0.0
    assert str(CHATTER_LIMIT) in str(compiled) and str(CHATTER_LIMIT) in str(python)


def test_contact_and_stick_slip_switches_are_located_by_one_root_finder():
    # drift (c): Newton + bisection, bisection and brentq located the same switches
    # a little apart; one root finder now gives the engines the same times, bit for bit
    ctrl = ImpedanceController(K=5, D=1, Kc=0.02, Ti=2.0, torque_limit=0.6)
    for friction in (None, JointFriction(coulomb=0.1, static=0.3)):
        compiled, python = _both(MODEL, ctrl, duration=1.5, reference=10.0,
                                 contact=ContactSpring(k=500.0, damping=2.0), surface=0.3,
                                 friction=friction)
        assert compiled.events.shape[0] >= 1
        np.testing.assert_array_equal(compiled.events, python.events)
        np.testing.assert_array_equal(compiled.x, python.x)


def test_the_kernel_runs_the_shared_semantics():
    # nothing of the hybrid semantics is written twice: the kernel calls compiled
    # twins of the plain functions the Python engine calls
    from forcekit.simulation import _hybrid, _kernel, _stepper

    assert _kernel.CHATTER_LIMIT is _hybrid.CHATTER_LIMIT is _stepper.CHATTER_LIMIT
    for name in ("start_sample", "whole_step", "resolve_step"):
        assert isinstance(getattr(_hybrid, name), types.FunctionType)
        assert name in _hybrid.advance_sample.__code__.co_names
    # the compiled loop runs the twin of the very sample the Python engine runs
    assert _kernel._advance_sample.py_func.__code__ is _hybrid.advance_sample.__code__
    assert "_advance_sample" in _kernel.run_core.py_func.__code__.co_names
    assert isinstance(_hybrid.advance_sample, types.FunctionType)
