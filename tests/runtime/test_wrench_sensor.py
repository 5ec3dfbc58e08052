"""WrenchSensorEffects: noise, low-pass and bias on any backend's wrench, deterministic by its seed."""

from __future__ import annotations

import math

import numpy as np
import pytest

from forcekit import ParameterError
from forcekit.control import SignalLayout, put_joint, put_wrench
from forcekit.runtime import RobotBackend, SimulatedJoint, WrenchSensorEffects
from forcekit.runtime import run_loop

LAYOUT = SignalLayout(2, wrench=True)


class FakeArm(RobotBackend):
    """Two joints; the wrench of cycle k is ``wrench(k)``; records what it was told."""

    n_joints = 2

    def __init__(self, wrench=lambda k: np.zeros(6)):
        self.wrench, self.k, self.torques, self.stopped = wrench, 0, [], False
        self.contact_wrench = "the true one"

    @property
    def layout(self):
        return LAYOUT

    def start(self, Ts, n_cycles):
        self.k, self.Ts = 0, Ts

    def read(self, m):
        put_joint(m, 2, 0, 0.1 * self.k, 0.0, math.nan)
        put_joint(m, 2, 1, -0.1 * self.k, 0.0, math.nan)
        put_wrench(m, 2, self.wrench(self.k))
        return True

    def write(self, torque):
        self.torques.append(np.array(torque, dtype=float))
        self.k += 1

    def stop(self):
        self.stopped = True


def read_cycles(backend, n, Ts=0.002):
    backend.start(Ts, n)
    out = []
    for _ in range(n):
        m = np.full(LAYOUT.size, np.nan)
        assert backend.read(m)
        out.append(m.copy())
        backend.write([0.0, 0.0])
    return np.array(out)


STEP = np.array([1.0, -2.0, 3.0, 0.1, -0.2, 0.3])


def test_no_effects_pass_everything_unchanged():
    raw = read_cycles(FakeArm(lambda k: STEP * k), 5)
    through = read_cycles(WrenchSensorEffects(FakeArm(lambda k: STEP * k)), 5)
    np.testing.assert_array_equal(through, raw)


def test_bias_and_low_pass_by_hand():
    Ts = 0.002
    fc = math.log(2.0) / (2 * math.pi * Ts)                 # a gain of 1/2 per sample
    sensor = WrenchSensorEffects(FakeArm(lambda k: STEP * (k > 0)), cutoff_hz=fc,
                                 bias=(0.5, 0, 0, 0, 0, -0.05))
    m = read_cycles(sensor, 4, Ts)
    w = m[:, LAYOUT.wrench_slice]
    np.testing.assert_allclose(w[:, 0], [0.5, 1.0, 1.25, 1.375], rtol=1e-14)
    np.testing.assert_allclose(w[:, 5], [-0.05, 0.1, 0.175, 0.2125], rtol=1e-14)
    np.testing.assert_array_equal(m[:, 1:3], read_cycles(FakeArm(), 4)[:, 1:3])   # angles unchanged
    np.testing.assert_array_equal(sensor.readings, w)


def test_noise_has_its_standard_deviations_and_repeats_with_its_seed():
    sensor = WrenchSensorEffects(FakeArm(), noise_N=0.05, noise_Nm=0.004, seed=3)
    w = read_cycles(sensor, 4000)[:, LAYOUT.wrench_slice]
    np.testing.assert_allclose(w.std(axis=0), [0.05] * 3 + [0.004] * 3, rtol=0.05)
    np.testing.assert_allclose(w.mean(axis=0), 0.0, atol=4 * 0.05 / math.sqrt(4000))
    again = read_cycles(sensor, 4000)[:, LAYOUT.wrench_slice]            # start() reseeds
    np.testing.assert_array_equal(again, w)
    other = WrenchSensorEffects(FakeArm(), noise_N=0.05, noise_Nm=0.004, seed=4)
    assert not np.array_equal(read_cycles(other, 10)[:, LAYOUT.wrench_slice], w[:10])


def test_it_is_a_backend_of_the_loop_and_passes_the_rest_through():
    arm = FakeArm(lambda k: STEP)
    sensor = WrenchSensorEffects(arm, bias=(1, 0, 0, 0, 0, 0))
    assert sensor.layout == LAYOUT and sensor.n_joints == 2 and sensor.command_mode == "torque"
    assert sensor.contact_wrench == "the true one"

    class Zero:
        Ts = 0.002
        n_joints = 2
        layout = LAYOUT
        seen = []

        def initial_state(self, position0, reference0=None):
            return np.zeros(1)

        def step(self, state, m):
            self.seen.append(np.array(m[LAYOUT.wrench_slice]))
            return np.zeros(2)

    law = Zero()
    run_loop(law, sensor, duration=0.01, clock="simulated")
    assert arm.stopped and len(law.seen) >= 5
    np.testing.assert_array_equal(law.seen[-1], STEP + [1, 0, 0, 0, 0, 0])


def test_refuses_a_backend_without_a_wrench_and_bad_settings():
    from forcekit.models import irb2000_joint1

    joint = SimulatedJoint(irb2000_joint1())
    with pytest.raises(ParameterError, match=r"backend SimulatedJoint: its layout .* has no wrench"):
        WrenchSensorEffects(joint)
    with pytest.raises(ParameterError, match="expected a RobotBackend"):
        WrenchSensorEffects(object())
    with pytest.raises(ParameterError, match="noise_N"):
        WrenchSensorEffects(FakeArm(), noise_N=-1.0)
    with pytest.raises(ParameterError, match=r"bias.*6 finite numbers"):
        WrenchSensorEffects(FakeArm(), bias=(1.0, 2.0))
    with pytest.raises(ParameterError, match="seed"):
        WrenchSensorEffects(FakeArm(), seed=-1)
    with pytest.raises(ParameterError, match="Nyquist frequency 250 Hz"):
        WrenchSensorEffects(FakeArm(), cutoff_hz=300.0).start(0.002, 10)
