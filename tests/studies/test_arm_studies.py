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
