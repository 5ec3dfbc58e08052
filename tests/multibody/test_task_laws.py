"""Task-space laws on the three-joint arm: impedance, gravity hold, equilibria, observer, admittance."""

import math

import numpy as np
import pytest

from forcekit import ParameterError
from forcekit.multibody import (
    Admittance,
    CartesianImpedance,
    Hold,
    Whiteboard,
    irb2000_arm,
    simulate_task,
)


@pytest.fixture(scope="module")
def free_arm():
    return irb2000_arm(board=None)


@pytest.fixture(scope="module")
def board_arm():
    return irb2000_arm(board=Whiteboard())


def _home_tool(arm):
    kin = arm.kinematics()
    kin.update(np.asarray(arm.home, dtype=float))
    return kin.position.copy()


def test_the_contract(free_arm):
    law = CartesianImpedance(free_arm)
    assert law.n_joints == 3 and law.command_mode == "torque" and law.task == "position"
    assert law.layout.n_joints == 3 and law.layout.wrench and law.layout.wrench_frame == "sensor"
    assert not law.uses_true_state and CartesianImpedance(free_arm, velocity="true").uses_true_state
    state = law.initial_state(free_arm.home)
    assert state.shape == (len(law.state_names),)
    np.testing.assert_array_equal(law.velocity(state), np.zeros(3))
    assert law.velocity == "observer"


def test_free_space_step_settles_at_the_reference(free_arm):
    target = _home_tool(free_arm) + np.array([0.03, -0.02, 0.02])
    law = CartesianImpedance(free_arm, trajectory=Hold(target), K_N_per_m=2000.0, D_Ns_per_m=120.0)
    res = simulate_task(free_arm, law, duration=0.7)
    err = np.linalg.norm(res.tool_position - target, axis=1)
    assert err[0] > 0.04
    # the joint friction leaves a little: |tau_f| / (J K) of about a millimetre
    assert err[-1] < 1.5e-3
    assert np.all(np.isfinite(res.torque))


def test_impedance_against_the_board_meets_the_equilibrium_along_the_normal(board_arm):
    board = board_arm.board
    d = board.push_direction
    K, depth = 600.0, 0.015
    start = _home_tool(board_arm)
    x_r = start + (board.depth(start) * -1.0 + depth) * d          # the reference 15 mm inside
    law = CartesianImpedance(board_arm, trajectory=Hold(x_r), K_N_per_m=K, D_Ns_per_m=60.0,
                             force_gain=0.5, Ti_s=0.2)
    res = simulate_task(board_arm, law, duration=1.0)
    k = board.stiffness_N_per_m
    x_inf, F_inf = law.equilibrium(direction=d, surface_stiffness_N_per_m=k,
                                   reference_m=float(d @ x_r), surface_m=float(d @ board.surface_point))
    assert math.isclose(F_inf, K * depth * k / (K + k))
    F = res.normal_force[-50:].mean()
    x = float(d @ res.tool_position[-50:].mean(axis=0))
    assert abs(F - F_inf) < 0.03 * F_inf
    assert abs(x - x_inf) < 0.2e-3


def _gravity_hold_drift(arm, duration, **options):
    law = CartesianImpedance(arm, K_N_per_m=0.0, D_Ns_per_m=0.0, K_rot_Nm_per_rad=0.0,
                             D_rot_Nms_per_rad=0.0, **options)
    res = simulate_task(arm, law, duration=duration)
    return float(np.max(np.linalg.norm(res.tool_position - res.tool_position[0], axis=1)))


@pytest.fixture(scope="module")
def frictionless_arm():
    # no joint friction to hold it: only the compensation does
    return irb2000_arm(board=None, joint_friction_Nm=0.0)


def test_gravity_compensation_holds_the_arm_with_zero_commanded_wrench(frictionless_arm):
    assert _gravity_hold_drift(frictionless_arm, 1.0) < 1e-3
    # and without it the same arm falls: the hold is the compensation's
    assert _gravity_hold_drift(frictionless_arm, 0.2, gravity_compensation=False) > 0.05


@pytest.mark.slow
def test_gravity_compensation_holds_the_arm_for_ten_seconds(frictionless_arm):
    assert _gravity_hold_drift(frictionless_arm, 10.0) < 1e-3


@pytest.mark.slow
def test_gravity_compensation_holds_the_flexible_arm_for_ten_seconds():
    # the law's rigid model at the measured motor angles, the springs deflected by gravity;
    # the joints' friction (the default) is the arm's own
    assert _gravity_hold_drift(irb2000_arm(board=None, flexible=True), 10.0) < 1e-3


def test_a_singular_target_gives_finite_bounded_torques(free_arm):
    # far out of reach: the arm stretches out (J loses rank), torques stay finite and clipped
    law = CartesianImpedance(free_arm, trajectory=Hold((3.0, 0.0, 0.8)), K_N_per_m=2000.0,
                             inertia_decoupling=True)
    res = simulate_task(free_arm, law, duration=0.5)
    assert np.all(np.isfinite(res.torque))
    assert np.all(np.abs(res.torque) <= np.asarray(free_arm.torque_limits) + 1e-9)
    kin = free_arm.kinematics()
    kin.update(res.q[-1])
    assert np.linalg.svd(kin.jacobian[:3], compute_uv=False)[-1] < 0.1     # near the singularity


def test_a_nan_measurement_gives_no_nan_torque(free_arm):
    law = CartesianImpedance(free_arm)
    s = law.initial_state(free_arm.home)
    m = np.full(law.layout.size, np.nan)
    m[0] = 0.0
    assert np.all(np.isfinite(law.step(s, m)))


def test_observer_velocities_beat_the_filtered_derivative(free_arm):
    target = _home_tool(free_arm) + np.array([0.03, -0.02, 0.02])
    errors = {}
    for source in ("observer", "derivative"):
        law = CartesianImpedance(free_arm, trajectory=Hold(target), velocity=source)
        res = simulate_task(free_arm, law, duration=0.6)
        # the estimate at each sample's measurement (the last sample has no step)
        e = res.velocity_estimate[:-1] - res.true_velocity[:-1]
        errors[source] = float(np.sqrt(np.mean(e ** 2)))
    assert errors["observer"] < 0.2 * errors["derivative"]
    assert errors["observer"] < 1e-3


def test_tunable_scales_and_bumpless_packed_steps(free_arm):
    law = CartesianImpedance(free_arm, K_N_per_m=1000.0)
    t = law.tunable()
    assert set(t) == {"K", "D"} and t["K"].value == 1.0
    half = law.with_parameters(K=0.5)
    assert half.stiffness_scale == 0.5 and half._model is law._model
    with pytest.raises(ParameterError, match="K"):
        law.with_parameters(K=-1.0)
    with pytest.raises(ParameterError, match="no run-time parameter"):
        law.with_parameters(F_ref=1.0)
    # the packed step with the other law's parameters is that law's step
    s1, s2 = law.initial_state(free_arm.home), half.initial_state(free_arm.home)
    m = np.zeros(law.layout.size)
    m[1:4] = free_arm.home
    m[1] += 0.01
    np.testing.assert_allclose(law.step_packed(half.parameters(), s1, m), half.step(s2, m))


def test_bad_law_input_is_refused(free_arm):
    with pytest.raises(ParameterError, match="velocity"):
        CartesianImpedance(free_arm, velocity="magic")
    with pytest.raises(ParameterError, match="semi-definite"):
        CartesianImpedance(free_arm, K_N_per_m=(100.0, -1.0, 100.0))
    with pytest.raises(ParameterError, match="Ti_s"):
        CartesianImpedance(free_arm, force_gain=0.1, Ti_s=1e-4)
    with pytest.raises(ParameterError, match="Nyquist"):
        CartesianImpedance(free_arm, observer_bandwidth_hz=400.0)
    with pytest.raises(ParameterError, match="task"):
        CartesianImpedance(free_arm, task="joint")


def test_admittance_on_the_position_servo_meets_the_equilibrium(board_arm):
    board = board_arm.board
    d = board.push_direction
    K, depth = 600.0, 0.015
    start = _home_tool(board_arm)
    x_r = start + (-board.depth(start) + depth) * d
    law = Admittance(board_arm, trajectory=Hold(x_r), K_N_per_m=K, D_Ns_per_m=150.0, M_kg=3.0)
    assert law.command_mode == "position"
    res = simulate_task(board_arm, law, duration=0.8)
    k = board.stiffness_N_per_m
    F_inf = K * depth * k / (K + k)
    # the 15 Hz servo is itself a spring in series: the force lies a little below
    F = res.normal_force[-50:].mean()
    assert 0.85 * F_inf < F < 1.03 * F_inf


def test_the_quaternion_error_is_the_rotation_vector_for_small_angles():
    from forcekit.multibody import quaternion_error

    def quat(axis, angle):
        axis = np.asarray(axis, dtype=float) / np.linalg.norm(axis)
        return np.concatenate([[math.cos(angle / 2)], math.sin(angle / 2) * axis])

    q = quat((0, 0, 1), 0.3)
    q_ref = quat((1, 2, 0), 0.01)
    # q_ref q^-1 for a small relative rotation about z: 2 vec ~ the rotation vector
    q_rel = quat((0, 0, 1), 0.3 + 0.02)
    np.testing.assert_allclose(quaternion_error(q_rel, q), [0, 0, 2 * math.sin(0.01)], atol=1e-12)
    np.testing.assert_allclose(quaternion_error(q, q), 0.0, atol=1e-15)
    # the shorter way round: -q is the same orientation
    np.testing.assert_allclose(quaternion_error(-q_ref, q), quaternion_error(q_ref, q), atol=1e-15)


def _iiwa_without_self_contacts():
    # MuJoCo's URDF import keeps contacts between non-adjacent links, which touch at this
    # pose: the test is about the law, so contacts are switched off
    import os
    import re

    pybullet_data = pytest.importorskip("pybullet_data")
    from forcekit.multibody import Arm

    arm = Arm.from_file(os.path.join(pybullet_data.getDataPath(), "kuka_iiwa/model.urdf"),
                        torque_limit=300.0)
    xml = re.sub(r"(<mujoco[^>]*>)", r'\1<option><flag contact="disable"/></option>', arm.xml, count=1)
    return Arm.from_xml(xml, joints=arm.joints, tool_site=arm.tool_site, sensor_site=arm.sensor_site,
                        torque_limit=300.0)


@pytest.mark.slow
def test_pose_task_with_nullspace_posture_on_a_seven_joint_arm():
    from forcekit.multibody import quaternion_error, rotation_quaternion

    arm = _iiwa_without_self_contacts()
    q0 = np.array([0.0, 0.5, 0.0, -1.2, 0.0, 0.8, 0.0])
    kin = arm.kinematics()
    kin.update(q0)
    target, q_start = kin.position + np.array([0.05, 0.03, -0.04]), rotation_quaternion(kin.rotation)
    law = CartesianImpedance(arm, trajectory=Hold(target), K_N_per_m=300.0, D_Ns_per_m=80.0,
                             K_rot_Nm_per_rad=2.0, D_rot_Nms_per_rad=0.1,
                             nullspace_stiffness_Nm_per_rad=2.0, nullspace_damping_Nms_per_rad=0.2,
                             posture=q0)
    assert law.task == "pose" and law.n_joints == 7
    res = simulate_task(arm, law, duration=2.0, q0=q0)
    assert np.linalg.norm(res.tool_position[-1] - target) < 2e-3
    kin.update(res.q[-1])
    assert np.linalg.norm(quaternion_error(q_start, rotation_quaternion(kin.rotation))) < 0.02


def test_task_inertia_is_exact_away_from_singularities_and_bounded_at_one(free_arm):
    from forcekit.multibody import task_inertia

    kin = free_arm.kinematics()
    kin.update(np.asarray(free_arm.home, dtype=float))
    J, M = np.array(kin.jacobian[:3]), np.array(kin.mass_matrix)
    np.testing.assert_allclose(task_inertia(J, M), np.linalg.inv(J @ np.linalg.solve(M, J.T)),
                               rtol=1e-10)
    singular = J.copy()
    singular[:, 2] = singular[:, 1]            # two joints moving the tool alike: rank 2
    L = task_inertia(singular, M)
    assert np.all(np.isfinite(L)) and np.allclose(L, L.T)
    assert np.abs(L).max() < 1e6


def _task_inertia_by_eigenvalues(J, M, damping=0.05):
    # the rule of task_inertia, always through the eigenvalues of J J^T (no shortcut)
    A = J @ np.linalg.solve(M, J.T)
    A = 0.5 * (A + A.T)
    s2 = np.linalg.eigvalsh(J @ J.T)
    t = 2.0 * damping
    s_min, s_max = math.sqrt(max(s2[0], 0.0)), math.sqrt(max(s2[-1], 0.0))
    if s_max <= 0.0:
        return np.zeros_like(A)
    if s_min < t:
        lam2 = damping ** 2 * (1.0 - (s_min / t) ** 2)
        A = A + (np.linalg.eigvalsh(A)[-1] * lam2 / s_max ** 2) * np.eye(A.shape[0])
    return np.linalg.inv(A)


@pytest.mark.parametrize("seed", range(40))
def test_the_task_inertia_shortcut_is_the_eigenvalue_rule_bit_for_bit(seed):
    from forcekit.multibody import task_inertia

    rng = np.random.default_rng(seed)
    # regular, near-singular and singular Jacobians (a row scaled towards zero)
    J = 3.0 * np.eye(3) + rng.normal(size=(3, 3))
    if seed % 2:
        J[2] *= 10.0 ** -rng.uniform(0, 4)
    B = rng.normal(size=(3, 3))
    M = B @ B.T + 0.1 * np.eye(3)
    assert np.array_equal(task_inertia(J, M), _task_inertia_by_eigenvalues(J, M))
