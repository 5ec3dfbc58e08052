"""The three-joint arm studies: gravity hold, push test, Fig 5.4 on one axis, observers.

Short versions of the registered studies (the full ones run in ``forcekit
reproduce``), asserting the same properties, and the measurement helpers on
synthetic records with known answers.
"""

from __future__ import annotations

import numpy as np
import pytest

from forcekit.studies import STUDIES, list_scenarios, load_scenario
from forcekit.studies._arm_runs import PushRun, fit_release, measured_stiffness, push_schedule

ARM_STUDIES = ("arm-gravity-hold", "arm-push", "arm-one-axis", "arm-observers")
SHORT_PRESS_S = 2.0


# --- the helpers, on records with known answers (no simulation) -------------------------------

def _synthetic_push(K, force_N, friction_N, windows_s=(0.5, 0.5, 0.8), Ts=0.002):
    """A tool on springs K (per axis) with a friction deadband: it stops friction / K short."""
    pushes, duration, windows = push_schedule(force_N, start_s=0.2, level_s=windows_s[0],
                                              release_s=windows_s[2])
    t = np.arange(int(round(duration / Ts)) + 1) * Ts
    applied = np.zeros((t.size, 3))
    for t0, f in pushes:
        applied[t >= t0 - 1e-9] = f
    reference = np.array([0.4, -0.1, 0.9])
    # statically: x = (F - friction sign) / K, approached from below while pushing
    offset = np.where(applied != 0.0, (applied - friction_N * np.sign(applied)) / np.asarray(K), 0.0)
    tool = reference + offset
    n = t.size
    run = PushRun(t, tool, np.zeros((n, 3)), np.zeros((n, 3)), np.zeros((n, 3)), applied, reference,
                  np.zeros((n - 1, 3)))
    return run, windows


def test_stiffness_from_increments_cancels_the_friction_deadband():
    K = (300.0, 500.0, 800.0)
    run, windows = _synthetic_push(K, force_N=5.0, friction_N=0.4)
    per_axis, full, deflection, residual = measured_stiffness(run, 5.0, windows)
    np.testing.assert_allclose(per_axis, K, rtol=1e-12)
    np.testing.assert_allclose(full, np.diag(K), rtol=1e-9, atol=1e-9)
    # the plain deflection F / x would be off by the deadband: 4.6 N / K, not 5 N / K
    np.testing.assert_allclose(np.diag(deflection), 4.6 / np.asarray(K), rtol=1e-12)
    np.testing.assert_allclose(residual, 0.0, atol=1e-15)


def test_release_fit_recovers_the_damping_ratio():
    Ts, zeta, wn, K = 0.002, 0.3, 12.0, 400.0
    t = np.arange(0.0, 1.5, Ts)
    wd = wn * np.sqrt(1 - zeta ** 2)
    x = 0.01 * np.exp(-zeta * wn * t) * (np.cos(wd * t) + zeta * wn / wd * np.sin(wd * t))
    tool = np.zeros((t.size, 3))
    tool[:, 1] = x
    z = np.zeros((t.size, 3))
    run = PushRun(t, tool, z, z, z, z, np.zeros(3), z[:-1])
    zeta_fit, D_fit = fit_release(run, 1, 0.0, t[-1], K)
    assert zeta_fit == pytest.approx(zeta, rel=0.01)
    # D = 2 zeta sqrt(K m), m = K / wn^2
    assert D_fit == pytest.approx(2 * zeta * np.sqrt(K * K / wn ** 2), rel=0.01)


# --- the registered studies -------------------------------------------------------------------

def test_registered_with_reproduce_and_simulate():
    for name in ARM_STUDIES:
        assert name in STUDIES and name in list_scenarios()
        study = load_scenario(name)
        assert study.name == name and set(study.commands) == {"reproduce", "simulate"}


def _passed(outcome):
    failed = [(c.id, c.value, c.tolerance) for c in outcome.checks if c.failed]
    assert not failed, failed
    assert outcome.checks and outcome.notes


def _drawn(outcome, axes_at_least):
    from forcekit.report import draw_figure

    (spec,) = outcome.figures
    assert spec.stem == outcome.name
    fig = draw_figure(spec)
    assert len(fig.axes) >= axes_at_least


def test_gravity_hold_short():
    from forcekit.studies._arm_studies import ArmGravityHoldStudy

    out = ArmGravityHoldStudy(duration_s=1.0, fall_s=0.5, poses=((0.0, 0.0, 0.0),)).run()
    _passed(out)
    drift = next(c for c in out.checks if c.id.startswith("drift"))
    fall = next(c for c in out.checks if c.id.startswith("falls"))
    assert drift.unit == "mm" and drift.value < 1.0 and fall.value > 10.0
    # without compensation it falls much more than the compensated arm drifts
    assert fall.value > 100 * drift.value
    _drawn(out, 2)


def test_push_gives_the_commanded_stiffness_per_axis(study_outcome):
    from forcekit.studies._arm_studies import PUSH_K

    # the registered study (6 s simulated), shared with the report's run of it
    out = study_outcome("arm-push")
    _passed(out)
    k = {c.id.split()[1]: c for c in out.checks if c.id.startswith("stiffness")}
    assert sorted(k) == ["x", "y", "z"]
    for axis, K in zip("xyz", PUSH_K):
        assert k[axis].thesis == K and abs(k[axis].value / K - 1) <= 0.05
    _drawn(out, 3)


def test_one_axis_short_reaches_the_equilibrium_of_fig54():
    from forcekit.studies._arm_studies import ArmOneAxisStudy

    out = ArmOneAxisStudy(runs=((5.0, 1.0),), duration_s=SHORT_PRESS_S).run()
    _passed(out)
    x = next(c for c in out.checks if c.id.startswith("x_inf"))
    F = next(c for c in out.checks if c.id.startswith("F_inf"))
    # the thesis' printed numbers for K = 5: 8.5 rad and 7.5 N
    assert (x.thesis, F.thesis) == (8.5, 7.5) and x.status == F.status == "assumption"
    assert "r = 1 cm" in x.assumption
    _drawn(out, 2)


def test_observers_short_compared_against_the_derivative():
    from forcekit.studies._arm_observers import ArmObserversStudy

    # the push runs are the registered studies' (cached per process), the hold a short one
    out = ArmObserversStudy(hold_s=1.0, sources=("observer", "derivative"), flexible=False).run()
    _passed(out)
    ids = {c.id for c in out.checks}
    assert {"observer beats the filtered derivative", "drift (velocity: observer)",
            "stiffness x, y, z (velocity: observer)", "stiffness x (velocity: derivative)"} <= ids
    _drawn(out, 2)


def test_a_push_on_the_tool_is_what_the_wrench_sensor_measures():
    """MujocoArm.apply_force acts on the tool's body: the F/T sensor (between wrist and tool)
    reads it, and the law's processed wrench is the push, exerted back (a joint-space force
    would bypass the sensor and leave the observer blind to it)."""
    from forcekit.multibody import CartesianImpedance
    from forcekit.studies._arm_runs import make_arm, run_pushes

    arm = make_arm("rigid")
    push = np.array([3.0, -2.0, 4.0])
    law = CartesianImpedance(arm, K_N_per_m=(1000.0, 1000.0, 1000.0), D_Ns_per_m=(300.0, 300.0, 300.0),
                             velocity="true")
    run = run_pushes(arm, law, q0=arm.home, duration=0.5, pushes=[(0.0, push)])
    kin = arm.kinematics()
    kin.update(np.asarray(run.q[-1]))
    processing = law._model.wrench          # the law's own (the arm's nominal tool load)
    wrench = processing.process(processing.initial_state(), run.sensor_wrench[-1],
                                np.asarray(kin.sensor_rotation))
    # the tool (0.3 kg) has nearly stopped: what is left is its inertia
    np.testing.assert_allclose(wrench[:3], -push, atol=0.1)
