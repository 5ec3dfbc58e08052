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
    res = simulate_task(free_arm, law, duration=1.0)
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
    res = simulate_task(board_arm, law, duration=1.5)
    k = board.stiffness_N_per_m
    x_inf, F_inf = law.equilibrium(direction=d, surface_stiffness_N_per_m=k,
                                   reference_m=float(d @ x_r), surface_m=float(d @ board.surface_point))
    assert math.isclose(F_inf, K * depth * k / (K + k))
    F = res.normal_force[-100:].mean()
    x = float(d @ res.tool_position[-100:].mean(axis=0))
    assert abs(F - F_inf) < 0.03 * F_inf
    assert abs(x - x_inf) < 0.2e-3


def _gravity_hold_drift(arm, duration):
    law = CartesianImpedance(arm, K_N_per_m=0.0, D_Ns_per_m=0.0, K_rot_Nm_per_rad=0.0,
                             D_rot_Nms_per_rad=0.0)
    res = simulate_task(arm, law, duration=duration)
    return float(np.max(np.linalg.norm(res.tool_position - res.tool_position[0], axis=1)))


def test_gravity_compensation_holds_the_arm_with_zero_commanded_wrench(free_arm):
    assert _gravity_hold_drift(free_arm, 1.0) < 1e-3


@pytest.mark.slow
def test_gravity_compensation_holds_the_arm_for_ten_seconds(free_arm):
    assert _gravity_hold_drift(free_arm, 10.0) < 1e-3


def test_a_singular_target_gives_finite_bounded_torques(free_arm):
    # far out of reach: the arm stretches out (J loses rank), torques stay finite and clipped
    law = CartesianImpedance(free_arm, trajectory=Hold((3.0, 0.0, 0.8)), K_N_per_m=2000.0,
                             inertia_decoupling=True)
    res = simulate_task(free_arm, law, duration=1.0)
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
    res = simulate_task(board_arm, law, duration=1.5)
    k = board.stiffness_N_per_m
    F_inf = K * depth * k / (K + k)
    # the 15 Hz servo is itself a spring in series: the force lies a little below
    F = res.normal_force[-100:].mean()
    assert 0.85 * F_inf < F < 1.03 * F_inf
