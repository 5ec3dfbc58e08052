"""MujocoArm: the arm on MuJoCo as a runtime backend; simulate_task's loop.

Sign conventions checked here: the raw F/T reading at rest is the NEGATIVE of the
tool's gravity wrench (the wrist holds the tool up), and pressing adds the wrench the
tool exerts on the board; ``contact_wrench`` is that exerted wrench (base frame, about
the tool site) and ``normal_force = push_direction @ contact_wrench[:3]``.
"""

from __future__ import annotations

import numpy as np
import pytest

from forcekit import DivergenceError, ParameterError, SamplingError
from forcekit.control import SignalLayout
from forcekit.multibody import MujocoArm, TaskResult, Whiteboard, irb2000_arm, simulate_task

G = 9.81


class GravityHold:
    """tau = g(q) (+ J^T f for a constant exerted force f) from the law's own model copy."""

    Ts = 0.002
    n_joints = 3

    def __init__(self, arm, force_N=(0.0, 0.0, 0.0)):
        self.kin = arm.kinematics()
        self.f = np.asarray(force_N, dtype=float)

    def initial_state(self, q, r=None):
        return np.zeros(0)

    def step(self, state, m):
        k = self.kin.update(m[1:4])
        return k.gravity + k.jacobian[:3].T @ self.f

    def velocity(self, state):
        return np.zeros(3)


@pytest.fixture(scope="module")
def arm():
    return irb2000_arm()


@pytest.fixture(scope="module")
def smooth():
    """The arm without Coulomb friction (statics are exact), a well-damped board."""
    return irb2000_arm(joint_friction_Nm=0.0, board=Whiteboard(damping_Ns_per_m=400.0))


@pytest.fixture(scope="module")
def pressed(smooth):
    """Pressing the board with 5 N along its normal for 0.8 s from 1 mm before it."""
    F = 5.0
    board = smooth.board
    q0 = smooth.kinematics().solve_position(board.surface_point - 0.001 * board.push_direction,
                                            smooth.home)
    law = GravityHold(smooth, F * board.push_direction)
    return F, simulate_task(smooth, law, duration=0.8, q0=q0)


def test_layout_and_records(arm):
    b = MujocoArm(arm)
    assert b.layout == SignalLayout(3, wrench=True, wrench_frame="sensor")
    assert b.provides_true_state and b.n_joints == 3 and b.command_mode == "torque"
    b.start(0.002, 5)
    m = np.full(b.layout.size, np.nan)
    b.read(m)
    assert np.allclose(m[1:4], arm.home) and np.all(m[4:7] == 0.0) and np.all(np.isnan(m[7:10]))
    ts = m[b.layout.true_state].reshape(3, 4)          # [phi1, w1, phi2, w2], rigid: phi1 = phi2
    assert np.allclose(ts[:, 0], arm.home) and np.allclose(ts[:, 2], arm.home)
    assert np.allclose(m[b.layout.wrench_slice], b.sensor_wrench[0])
    for _ in range(5):
        b.write(np.zeros(3))
    b.write(np.zeros(3))                               # beyond the run: ignored
    assert b.q.shape == (6, 3) and b.link_q.shape == (6, 3) and b.true_velocity.shape == (6, 3)
    assert b.torque.shape == (5, 3) and b.tool_position.shape == (6, 3)
    assert b.sensor_wrench.shape == (6, 6) and b.contact_wrench.shape == (6, 6)
    assert b.normal_force.shape == (6,) and b.board_displacement.shape == (6,)
    assert b.sensor_rotation.shape == (6, 3, 3)
    assert np.allclose(b.t, np.arange(6) * 0.002)
    assert b.q[-1, 1] != arm.home[1]                   # no torque: it falls
    no_truth = MujocoArm(arm, true_state=False)
    no_truth.start(0.002, 1)
    no_truth.read(m)
    assert np.all(np.isnan(m[no_truth.layout.true_state]))


def test_raw_sensor_at_rest_is_minus_the_tools_gravity_wrench(arm):
    b = MujocoArm(arm)
    b.start(0.002, 1)
    R = b.sensor_rotation[0]                           # base <- sensor
    weight = R.T @ np.array([0.0, 0.0, -arm.tool_mass_kg * G])   # gravity on the tool, sensor frame
    assert arm.tool_mass_kg == pytest.approx(0.3)
    assert np.allclose(arm.tool_cog_m, [0.0, 0.048, 0.0])
    expected = -np.r_[weight, np.cross(arm.tool_cog_m, weight)]
    assert np.allclose(b.sensor_wrench[0], expected, atol=1e-9)
    # the tool's gravity shows in the reading: several newtons and a torque
    assert np.linalg.norm(b.sensor_wrench[0, :3]) == pytest.approx(0.3 * G)
    assert np.linalg.norm(b.sensor_wrench[0, 3:]) > 0.1


def test_gravity_compensation_holds_the_arm(arm):
    res = simulate_task(arm, GravityHold(arm), duration=0.5)
    assert isinstance(res, TaskResult)
    drift = np.abs(res.tool_position - res.tool_position[0]).max()
    assert drift < 1e-6
    assert res.q.shape == (251, 3) and res.velocity_estimate.shape == (251, 3)
    assert res.torque.shape == (250, 3) and res.fault is None
    cols = res.columns()
    assert "normal_force_N" in cols and all(len(c) == 251 for c in cols.values())


def test_pressing_the_board_the_contact_equals_the_board_spring(smooth, pressed):
    F, res = pressed
    board = smooth.board
    d = board.push_direction
    fn, disp = res.normal_force[-1], res.board_displacement[-1]
    assert fn == pytest.approx(F, rel=1e-3)                           # the commanded push
    assert fn == pytest.approx(board.stiffness_N_per_m * disp, rel=1e-3)  # = the board's spring
    w = res.contact_wrench[-1]
    assert np.allclose(w[:3], fn * d, atol=1e-9)                     # exerted, into the board
    assert d @ w[:3] == pytest.approx(fn)
    assert np.linalg.norm(w[3:]) < 1e-6                               # frictionless point contact
    assert board.depth(res.tool_position[-1]) == pytest.approx(disp, abs=2e-4)
    assert np.all(res.normal_force >= 0) and res.normal_force[0] == 0.0
    # the raw sensor: minus the tool's gravity plus the exerted wrench, moved to the sensor
    kin = smooth.kinematics().update(res.link_q[-1])
    R = kin.sensor_rotation
    weight = R.T @ np.array([0.0, 0.0, -smooth.tool_mass_kg * G])
    exerted = R.T @ w[:3]
    expected = np.r_[-weight + exerted,
                     -np.cross(smooth.tool_cog_m, weight) + np.cross(smooth.tool_offset_m, exerted)]
    assert np.allclose(res.sensor_wrench[-1], expected, atol=2e-3)


def test_torques_are_clipped_to_the_limits(arm):
    b = MujocoArm(arm)
    b.start(0.002, 1)
    b.write(np.array([1e4, -1e4, 50.0]))
    assert np.array_equal(b.torque[0], [400.0, -400.0, 50.0])
    with pytest.raises(ParameterError, match=r"expected \(3,\)"):
        b.write(np.zeros(2))


def test_a_period_not_a_whole_number_of_physics_steps_is_refused(arm):
    with pytest.raises(SamplingError, match="whole multiple"):
        MujocoArm(arm).start(0.0025, 10)
    law = GravityHold(arm)
    law.Ts = 0.0015
    with pytest.raises(SamplingError):
        simulate_task(arm, law, duration=0.1)


def test_divergence_is_detected(arm):
    b = MujocoArm(arm, divergence_limit=0.05)
    b.start(0.002, 500)
    with pytest.raises(DivergenceError, match="exceeded 0.05 rad/s") as info:
        for _ in range(500):
            b.write(np.zeros(3))                       # it falls, faster than the limit
    assert 0 < info.value.time < 1.0


def test_an_external_push_at_the_tool_site_moves_it(arm):
    b = MujocoArm(arm)
    hold = GravityHold(arm)
    b.start(0.002, 50)
    b.apply_force([0.0, 0.0, 200.0])
    m = np.full(b.layout.size, np.nan)
    for _ in range(50):
        b.read(m)
        b.write(hold.step(None, m))
    assert b.tool_position[-1, 2] - b.tool_position[0, 2] > 1e-3        # pushed up
    with pytest.raises(ParameterError, match="3-vectors"):
        b.apply_force([1.0, 2.0])


def test_bad_arguments_are_refused(arm):
    with pytest.raises(ParameterError, match="Arm"):
        MujocoArm("arm")
    with pytest.raises(ParameterError, match="'torque' or 'position'"):
        MujocoArm(arm, command_mode="velocity")
    with pytest.raises(ParameterError, match="3 finite joint angles"):
        MujocoArm(arm, q0=[0.0, 1.0])
    with pytest.raises(ParameterError, match="start"):
        MujocoArm(arm).read(np.zeros(28))


def test_position_mode_servos_to_the_commanded_angles(arm):
    b = MujocoArm(arm, command_mode="position")
    assert b.command_mode == "position"
    b.start(0.002, 500)
    target = arm.home + np.array([-0.05, -0.05, 0.05])        # away from the board
    for _ in range(500):
        b.write(target)
    assert np.allclose(b.q[-1], target, atol=1e-4)        # within friction / servo stiffness
    assert np.all(np.abs(b.torque) <= np.array(arm.torque_limits))
