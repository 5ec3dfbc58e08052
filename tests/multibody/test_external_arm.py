"""An arm forcekit did not write: the 7-joint KUKA LBR iiwa URDF that pybullet_data ships,
loaded through MuJoCo's URDF importer (``pybullet`` is in the ``test`` extra)."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from forcekit.multibody import Arm, MujocoArm, simulate_task

pybullet_data = pytest.importorskip("pybullet_data")

#: A bent pose, away from the stretched (singular) zero pose.
POSE = np.array([0.2, 0.5, -0.3, -1.2, 0.4, 0.8, 0.1])


@pytest.fixture(scope="module")
def iiwa():
    return Arm.from_file(pybullet_data.getDataPath() + "/kuka_iiwa/model.urdf", home=POSE)


class GravityHold:
    Ts = 0.002
    n_joints = 7

    def __init__(self, arm):
        self.kin = arm.kinematics()

    def initial_state(self, q, r=None):
        return np.zeros(0)

    def step(self, state, m):
        return self.kin.update(m[1:8]).gravity.copy()


def test_joints_found_and_motors_and_sensor_added(iiwa):
    assert iiwa.joints == tuple(f"lbr_iiwa_joint_{i}" for i in range(1, 8))
    assert iiwa.n_joints == 7 and iiwa.name == "model"
    assert iiwa.actuator_names == tuple("motor_" + j for j in iiwa.joints)
    assert iiwa.torque_limits == (300.0,) * 7                    # the URDF's effort limits
    m = iiwa.model
    assert list(m.sensor_type) == [mujoco.mjtSensor.mjSENS_FORCE, mujoco.mjtSensor.mjSENS_TORQUE]
    tool_body = m.site_bodyid[iiwa.site_id(iiwa.tool_site)]
    assert iiwa.body_names[tool_body] == "lbr_iiwa_link_7"
    assert m.site_bodyid[iiwa.site_id(iiwa.sensor_site)] == tool_body
    assert iiwa.tool_mass_kg == pytest.approx(0.3)                # link 7's, from the URDF
    assert 1.0 < iiwa.reach_m < 1.5
    assert np.array_equal(iiwa.home, POSE)


def test_kinematics_match_finite_differences(iiwa, jacobian_matches_finite_differences):
    J = jacobian_matches_finite_differences(iiwa.kinematics(), POSE)
    assert np.linalg.matrix_rank(J) == 6


def test_gravity_compensation_holds_it_still(iiwa):
    res = simulate_task(iiwa, GravityHold(iiwa), duration=1.0)
    assert np.abs(res.tool_position - res.tool_position[0]).max() < 1e-5      # m over 1 s
    assert np.abs(res.q - POSE).max() < 1e-4
    b = MujocoArm(iiwa)
    b.start(0.002, 1)
    # without it, it falls
    for _ in range(1):
        b.write(np.zeros(7))
    assert np.abs(b.true_velocity[-1]).max() > 1e-3


@pytest.mark.parametrize("velocity", ["observer", "derivative"])
def test_a_cartesian_impedance_holds_it_with_the_commanded_stiffness(iiwa, velocity):
    from forcekit.multibody import CartesianImpedance

    # the default observer too: the iiwa's last joint is light (1e-3 kg m^2 against 0.5 N m s/rad
    # of damping), so its damping must be taken implicitly over the period or the estimate diverges
    K, push = 1000.0, 10.0
    law = CartesianImpedance(iiwa, K_N_per_m=K, D_Ns_per_m=150.0, velocity=velocity)
    assert law.task == "pose"                            # seven joints: the full pose
    backend = MujocoArm(iiwa)
    backend.apply_force([push, 0.0, 0.0])
    res = simulate_task(iiwa, law, duration=0.8, backend=backend)
    moved = res.tool_position[-1] - res.tool_position[0]
    assert moved[0] == pytest.approx(push / K, rel=0.02)
    assert np.abs(moved[1:]).max() < 1e-4
    assert np.all(np.isfinite(res.torque))
