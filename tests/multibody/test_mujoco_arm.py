"""MujocoArm: the arm on MuJoCo as a runtime backend; simulate_task's loop."""

from __future__ import annotations

import numpy as np
import pytest

from forcekit.control import SignalLayout
from forcekit.multibody import MujocoArm, TaskResult, irb2000_arm, simulate_task


class GravityHold:
    """tau = g(q) from the law's own model copy: the arm should stay put."""

    Ts = 0.002
    n_joints = 3

    def __init__(self, arm):
        self.kin = arm.kinematics()

    def initial_state(self, q, r=None):
        return np.zeros(0)

    def step(self, state, m):
        return self.kin.update(m[1:4]).gravity.copy()

    def velocity(self, state):
        return np.zeros(3)


@pytest.fixture(scope="module")
def arm():
    return irb2000_arm()


def test_layout_and_records(arm):
    b = MujocoArm(arm)
    assert b.layout == SignalLayout(3, wrench=True, wrench_frame="sensor")
    assert b.provides_true_state and b.n_joints == 3
    b.start(0.002, 5)
    m = np.full(b.layout.size, np.nan)
    b.read(m)
    assert np.allclose(m[1:4], arm.home) and np.all(m[4:7] == 0.0)
    for _ in range(5):
        b.write(np.zeros(3))
    assert b.q.shape == (6, 3) and b.torque.shape == (5, 3) and b.tool_position.shape == (6, 3)
    assert b.sensor_wrench.shape == (6, 6) and b.contact_wrench.shape == (6, 6)
    assert b.normal_force.shape == (6,) and b.board_displacement.shape == (6,)
    assert np.allclose(b.t, np.arange(6) * 0.002)


def test_gravity_compensation_holds_the_arm(arm):
    res = simulate_task(arm, GravityHold(arm), duration=0.5)
    assert isinstance(res, TaskResult)
    drift = np.abs(res.tool_position - res.tool_position[0]).max()
    assert drift < 1e-6
    assert res.q.shape == (251, 3) and res.velocity_estimate.shape == (251, 3)
    assert "normal_force_N" in res.columns()
