"""The shipped IRB2000-like arm: geometry, home pose, board, flexible joints."""

from __future__ import annotations

import numpy as np
import pytest

from forcekit import ParameterError
from forcekit.multibody import Whiteboard, irb2000_arm


@pytest.fixture(scope="module")
def arm():
    return irb2000_arm()


def test_home_puts_the_pen_before_the_board_centre(arm):
    kin = arm.kinematics().update(arm.home)
    board = arm.board
    assert np.allclose(kin.position, board.surface_point - 0.02 * board.push_direction, atol=1e-8)
    assert arm.joints == ("joint1", "joint2", "joint3") and arm.motor_joints is None
    assert arm.tool_site == "tool_site" and arm.sensor_site == "ft_sensor"
    assert "whiteboard" in arm.body_names and "whiteboard" not in arm.rigid().body_names


def test_rigid_copy_of_the_flexible_arm_has_the_same_kinematics(arm):
    flex = irb2000_arm(flexible=True)
    assert flex.motor_joints == ("joint1_motor", "joint2_motor", "joint3_motor")
    assert flex.rigid().joints == flex.joints and flex.rigid().motor_joints is None
    assert np.allclose(flex.home, arm.home)
    a = arm.kinematics().update(arm.home)
    b = flex.kinematics().update(flex.home)
    assert np.allclose(a.position, b.position) and np.allclose(a.mass_matrix, b.mass_matrix)


def test_an_unreachable_board_is_refused_with_the_reach():
    with pytest.raises(ParameterError, match=r"reach is 1\.56 m"):
        irb2000_arm(board=Whiteboard(centre_m=(1.7, 0.75)))


@pytest.mark.parametrize("tilt", [0.0, 5.0, 10.0])
def test_the_10cm_circle_is_well_inside_the_workspace(tilt):
    arm = irb2000_arm(board=Whiteboard(tilt_deg=tilt))
    kin = arm.kinematics()
    q = arm.home
    smallest = np.inf
    for p in arm.board.circle(0.05, 24):
        q = kin.solve_position(p, q)
        assert np.allclose(kin.update(q).position, p, atol=1e-6)
        smallest = min(smallest, np.linalg.svd(kin.jacobian[:3], compute_uv=False)[-1])
        assert abs(q[0]) < 0.3                        # joint 1 stays near the board's normal
    assert smallest > 0.3                              # far from the singular poses (m/rad)


def test_joint_one_moves_the_pen_along_the_board_normal(arm):
    kin = arm.kinematics().update(arm.home)
    d = arm.board.push_direction
    J = kin.jacobian[:3]
    assert abs(d @ J[:, 0]) / np.linalg.norm(J[:, 0]) > 0.98
    assert np.all(np.abs(d @ J[:, 1:]) / np.linalg.norm(J[:, 1:], axis=0) < 0.1)


@pytest.fixture(scope="module")
def flexible():
    return irb2000_arm(flexible=True, board=None)


def test_flexible_joints_start_deflected_by_gravity_and_ring_at_the_identified_resonance(flexible):
    from forcekit.multibody import MujocoArm
    from forcekit.multibody._irb2000 import SCALING_POSE

    b = MujocoArm(flexible, q0=SCALING_POSE)
    kin = flexible.kinematics()
    N = 400
    b.start(0.002, N)
    m = np.full(b.layout.size, np.nan)
    b.read(m)
    ts = m[b.layout.true_state].reshape(3, 4)          # [phi1, w1, phi2, w2]
    assert np.allclose(ts[:, 2], SCALING_POSE) and np.allclose(m[1:4], ts[:, 0])
    g = kin.update(SCALING_POSE).gravity
    deflection = ts[:, 0] - ts[:, 2]
    assert deflection[1] != 0 and np.allclose(deflection * _stiffness(b), g, rtol=1e-9, atol=1e-9)
    for k in range(N):
        b.read(m)
        tau = kin.update(m[1:4]).gravity.copy()
        if k == 10:
            tau[0] += 200.0                            # a tap on joint one's motor
        b.write(tau)
    x = (b.q - b.link_q)[20:, 0]
    x = x - x.mean()
    crossings = np.where(np.diff(np.sign(x)) != 0)[0][:16]
    hz = (len(crossings) - 1) / 2 / ((crossings[-1] - crossings[0]) * 0.002)
    import warnings

    from forcekit.models import irb2000_joint1
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        p = irb2000_joint1().physical()
    resonance_hz = np.sqrt(p.k * (1 / p.J1 + 1 / p.J2)) / (2 * np.pi)
    assert hz == pytest.approx(resonance_hz, rel=0.05)
    # the motor side is what the encoders read, the link side lags behind it
    assert not np.allclose(b.q, b.link_q)


def _stiffness(backend):
    """The spring tendons' stiffness (N m/rad), joint by joint."""
    import mujoco

    m = backend.arm.model
    return np.array([m.tendon_stiffness[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_TENDON, j + "_spring")]
                     for j in backend.arm.joints])


def test_flexible_parameters_are_joint_ones_scaled_by_the_link_inertia(flexible):
    import mujoco
    import warnings

    from forcekit.models import irb2000_joint1
    from forcekit.multibody import MujocoArm
    from forcekit.multibody._irb2000 import SCALING_POSE

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        p = irb2000_joint1().physical()
    m = flexible.model
    k = _stiffness(MujocoArm(flexible))
    rigid = flexible.rigid().model
    armature = np.array([m.dof_armature[m.jnt_dofadr[flexible.joint_id(j + "_motor")]]
                         for j in flexible.joints])
    assert np.allclose(rigid.dof_armature, armature)   # the rigid copy carries the rotors
    link = np.diag(flexible.kinematics().update(SCALING_POSE).mass_matrix) - armature
    assert np.allclose(k / link, p.k / p.J2, rtol=1e-5)   # MJCF text keeps 6 digits
    assert np.allclose(armature / link, p.J1 / p.J2, rtol=1e-5)
    tendon = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_TENDON, j + "_spring") for j in flexible.joints]
    assert np.allclose(m.tendon_damping[tendon] / link, p.d / p.J2, rtol=1e-5)
