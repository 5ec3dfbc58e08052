"""The planar arm on MuJoCo: kinematics, task-space impedance, the 2-D screen of eq. (5.1)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from forcekit import DivergenceError, ParameterError, SamplingError
from forcekit.control import Measurement, SignalLayout, Wrench, impedance_equilibrium
from forcekit.multibody import PlanarArm, SimulatedArm, TaskSpaceImpedance, simulate_arm
from forcekit.runtime import SafetyLimits, read_log, run_loop

ARM = PlanarArm()


@pytest.fixture(scope="module")
def pressing():
    """K = 200 N/m, D = 20 N s/m; the reference 5 cm behind the screen (k = 2000 N/m)."""
    ctrl = TaskSpaceImpedance(ARM, K=200.0, D=20.0)
    xr = ARM.screen_position + 0.05
    return ctrl, xr, simulate_arm(ARM, ctrl, duration=8.0, reference=(xr, 0.0))


def test_kinematics_agree_with_the_closed_form():
    # MuJoCo's tip position and Jacobian against x = l1 c1 + l2 c12, z = l1 s1 + l2 s12
    l1, l2 = ARM.lengths
    law = TaskSpaceImpedance(ARM)
    rng = np.random.default_rng(0)
    for q in rng.uniform(-2.5, 2.5, (10, 2)):
        x, J = law.tip(q)
        c1, s1, c12, s12 = math.cos(q[0]), math.sin(q[0]), math.cos(q.sum()), math.sin(q.sum())
        np.testing.assert_allclose(x, [l1 * c1 + l2 * c12, l1 * s1 + l2 * s12], atol=1e-12)
        np.testing.assert_allclose(J, [[-l1 * s1 - l2 * s12, -l2 * s12], [l1 * c1 + l2 * c12, l2 * c12]],
                                   atol=1e-12)
        q_ik = ARM.inverse_kinematics(x, elbow="down" if math.sin(q[1]) >= 0 else "up")
        np.testing.assert_allclose(law.tip(q_ik)[0], x, atol=1e-12)


def test_free_space_reaches_the_reference_exactly():
    # gravity is compensated with the plant's own model: no static error
    ctrl = TaskSpaceImpedance(ARM, K=200.0, D=20.0)
    res = simulate_arm(ARM, ctrl, duration=5.0, reference=(0.4, 0.2))
    np.testing.assert_allclose(res.tip[-1], [0.4, 0.2], atol=1e-9)
    assert np.all(res.force == 0.0) and np.all(res.screen == 0.0)


def test_without_gravity_compensation_the_tip_sags_by_g_over_k():
    ctrl = TaskSpaceImpedance(ARM, K=200.0, D=20.0, gravity_compensation=False)
    res = simulate_arm(ARM, ctrl, duration=6.0, reference=(0.4, 0.2))
    assert res.tip[-1, 1] < 0.2 - 0.01          # the load pulls the tip down


def test_pressing_the_screen_settles_at_eqs_5_5_and_5_6_in_2d(pressing):
    ctrl, xr, res = pressing
    K, k, xc = 200.0, ARM.screen_stiffness, ARM.screen_position
    x_inf, F_inf = impedance_equilibrium(K, k, xr, xc)          # eqs. (5.5)-(5.6), in meters
    x, z = res.tip[-1]
    F, s = res.force[-1], res.screen[-1]
    # the balance of forces at rest: impedance K (xr - x) = contact force = spring k s
    assert K * (xr - x) == pytest.approx(F, rel=1e-6)
    assert k * s == pytest.approx(F, rel=1e-6)
    # and the thesis' stationary point, up to MuJoCo's contact penetration p = xc + s - x
    p = xc + s - x
    assert 0 <= -p < 1e-5
    assert x == pytest.approx(x_inf, abs=1e-5) and F == pytest.approx(F_inf, rel=1e-3)
    assert x == pytest.approx((K * xr + k * (xc - p)) / (K + k), abs=1e-9)
    assert abs(z) < 1e-9                                  # frictionless screen: no tangential force
    assert np.max(np.abs(res.torque)) <= ARM.torque_limit


def test_velocity_estimate_is_the_ramp_invariant_filtered_derivative():
    ctrl = TaskSpaceImpedance(ARM, K=1.0, D=0.0, Ts=0.005, derivative_time_constant=0.01)
    state = ctrl.initial_state([0.0, 0.0], [0.0, 0.0])
    for n in range(1, 400):
        ctrl.step(state, Measurement(n * ctrl.Ts, np.array([0.3, -0.2]) * n * ctrl.Ts))
    np.testing.assert_allclose(ctrl.velocity(state), [0.3, -0.2], rtol=1e-12)  # a ramp's slope, exactly


def test_the_law_has_the_contract_of_every_law():
    # a two-joint law: Ts, initial_state, step over the two-joint signals, torques per joint
    law = TaskSpaceImpedance(ARM, K=200.0, D=20.0)
    assert law.n_joints == 2 and law.layout == SignalLayout(2) and law.reference_unit == "m"
    q0 = ARM.inverse_kinematics((0.45, 0.0))
    a, b = law.initial_state(q0, [0.5, 0.1]), law.initial_state(q0, [0.5, 0.1])
    wrench = Wrench(force=(-3.0, 0.0, 0.0), frame="base")
    for k in range(20):
        q = q0 + 0.01 * k * np.array([1.0, -0.5])
        m = Measurement(k * law.Ts, q, reference=[0.5, 0.1], wrench=wrench)
        tau = law.step(a, m)
        assert tau.shape == (2,) and np.all(np.isfinite(tau))
        # the vector of the same measurement, without its wrench: the same torques
        np.testing.assert_array_equal(law.step(b, Measurement(m.t, q, reference=[0.5, 0.1]).to_array()), tau)
    np.testing.assert_array_equal(a, b)
    with pytest.raises(ParameterError, match="two-joint layout"):
        law.step(a, np.zeros(8))


def test_the_old_session_spelling_still_works_with_a_warning():
    law = TaskSpaceImpedance(ARM, K=200.0, D=20.0)
    q0 = ARM.inverse_kinematics((0.45, 0.0))
    with pytest.warns(DeprecationWarning, match="session"):
        sess = law.session(q0)
    state = law.initial_state(q0, [0.5, 0.1])
    for k in range(10):
        q = q0 + 0.01 * k
        np.testing.assert_array_equal(sess.step(q, np.array([0.5, 0.1])),
                                      law.step(state, Measurement(k * law.Ts, q, reference=[0.5, 0.1])))
    np.testing.assert_array_equal(sess.velocity, law.velocity(state))
    np.testing.assert_array_equal(sess.tip(q0)[1], law.tip(q0)[1])


def test_the_arm_under_the_runtime_loop_equals_its_simulation(tmp_path):
    # the multibody law under run_loop, against the arm as a backend: the same numbers
    # as simulate_arm, bit for bit (the loop's supervisor sees the same joint signals)
    law = TaskSpaceImpedance(ARM, K=200.0, D=20.0)
    ref = (ARM.screen_position + 0.05, 0.0)
    res = simulate_arm(ARM, law, duration=1.5, reference=ref)
    arm = SimulatedArm(ARM)
    rep = run_loop(law, arm, duration=1.5, reference=ref, clock="simulated",
                   limits=SafetyLimits(torque=(60.0, 60.0)), log=tmp_path / "arm.fklog")
    assert rep.completed and rep.n_joints == 2
    np.testing.assert_array_equal(rep.position, res.q)
    np.testing.assert_array_equal(np.clip(rep.command[:-1], -ARM.torque_limit, ARM.torque_limit),
                                  res.torque)
    np.testing.assert_array_equal(arm.torque, res.torque)
    np.testing.assert_array_equal(arm.tip, res.tip)
    np.testing.assert_array_equal(arm.force, res.force)
    np.testing.assert_array_equal(rep.reference, np.tile(ref, (rep.t.size, 1)))
    log = read_log(rep.log)
    assert log.units["reference[0]"] == "m" and log.units["torque[1]"] == "Nm"
    np.testing.assert_array_equal(log.columns["position[1]"], res.q[:, 1])
    assert res.force[-1] > 1.0                        # it pressed the screen
    # the tip's wrench: the screen pushes back along -x with the normal force, no torque
    np.testing.assert_allclose(arm.wrench[:, 0], -res.force, rtol=0, atol=1e-12)
    np.testing.assert_allclose(arm.wrench[:, 1:], 0.0, rtol=0, atol=1e-12)
    assert arm.stopped


def test_bad_input():
    with pytest.raises(ParameterError, match="TaskSpaceImpedance.K"):
        TaskSpaceImpedance(ARM, K=[[1.0, 2.0], [0.0, 1.0]])                # not symmetric
    with pytest.raises(ParameterError, match="positive definite"):
        TaskSpaceImpedance(ARM, K=[100.0, -1.0])
    with pytest.raises(ParameterError, match="TaskSpaceImpedance.D"):
        TaskSpaceImpedance(ARM, D=np.ones((3, 3)))
    with pytest.raises(ParameterError, match="arm"):
        TaskSpaceImpedance("arm")
    with pytest.raises(ParameterError, match="screen_position"):
        PlanarArm(screen_position=2.0)
    with pytest.raises(ParameterError, match="PlanarArm.masses"):
        PlanarArm(masses=(1.0, -1.0))
    with pytest.raises(ParameterError, match="out of reach"):
        ARM.inverse_kinematics((2.0, 0.0))
    with pytest.raises(SamplingError, match="whole multiple"):
        simulate_arm(ARM, TaskSpaceImpedance(ARM, Ts=0.0025 + 1e-4), duration=1.0, reference=(0.4, 0.0))
    with pytest.raises(ParameterError, match="reference"):
        simulate_arm(ARM, TaskSpaceImpedance(ARM), duration=1.0, reference=(0.4,))
    with pytest.raises(DivergenceError):
        # a stiffness far beyond what a 5 ms loop can hold
        simulate_arm(PlanarArm(torque_limit=1e6), TaskSpaceImpedance(ARM, K=1e6, D=0.0),
                     duration=2.0, reference=(0.4, 0.2), divergence_limit=1e2)


def test_arm_result_exports_to_csv_parquet_and_pandas(pressing, tmp_path):
    pd = pytest.importorskip("pandas")
    res = pressing[2]
    cols = res.columns()
    assert list(cols) == ["t_s", "q1_rad", "q2_rad", "tip_x_m", "tip_z_m", "force_N", "screen_m",
                          "tau1_Nm", "tau2_Nm"]
    frame = res.to_pandas()
    np.testing.assert_array_equal(frame["tip_x_m"].to_numpy(), res.tip[:, 0])
    np.testing.assert_array_equal(frame[["tau1_Nm", "tau2_Nm"]].to_numpy()[:-1], res.torque)
    assert frame[["tau1_Nm", "tau2_Nm"]].iloc[-1].isna().all()     # held torque: none after the end
    assert frame.attrs["Ts"] == pytest.approx(pressing[0].Ts)
    pd.testing.assert_frame_equal(pd.read_csv(res.to_csv(tmp_path / "arm.csv")), frame, check_exact=True,
                                  check_dtype=False)
    pd.testing.assert_frame_equal(pd.read_parquet(res.to_parquet(tmp_path / "arm.parquet")), frame,
                                  check_exact=True)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["arm.csv", "arm.parquet"]   # atomic: no temporaries
