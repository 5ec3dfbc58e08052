"""arm-tool-gravity: the pen's load identified on the MuJoCo arm, the tool swept (a short sweep)."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("mujoco")

from forcekit.studies import load_scenario  # noqa: E402
from forcekit.studies._tool_gravity_study import (  # noqa: E402
    FORCE_LIMIT_N,
    TORQUE_LIMIT_NM,
    ToolGravityStudy,
    model_tool_load,
)


@pytest.fixture(scope="module")
def outcome():
    # a short sweep (the report's: 7 stops through the whole range, test_the_full_study below)
    return ToolGravityStudy(n_stops=2, move_s=0.6, rest_s=0.25, window_s=0.05, average_s=0.05,
                            sweep_ranges_rad=((-0.3, 0.3), (-0.2, 0.2), (-1.0, 1.0))).run()


def by_id(outcome, name):
    (check,) = [c for c in outcome.checks if c.id == name]
    return check


def test_the_identified_load_is_the_models_and_the_compensated_wrench_stays_below_the_limits(outcome):
    assert outcome.passed, [(c.id, c.value, c.tolerance) for c in outcome.checks if c.failed]
    assert by_id(outcome, "identified tool mass").value <= 1e-4
    assert by_id(outcome, "identified centre of gravity").value <= 1e-4
    assert by_id(outcome, "compensated force at rest").value < FORCE_LIMIT_N
    assert by_id(outcome, "compensated torque at rest").value < TORQUE_LIMIT_NM
    # the raw reading did carry the tool's weight (~2.9 N): the check is not vacuous
    spec = outcome.figures[0]
    raw_force = np.linalg.norm(spec.data["raw"][:, :3], axis=1)
    assert raw_force.min() > 2.0


def test_the_processed_wrench_is_the_contact_wrench_pressing_the_board(outcome):
    check = by_id(outcome, "processed wrench = contact wrench")
    assert check.passed and check.value <= 0.01 and "pressing with" in check.run


def test_the_noisy_run_stays_below_the_raw_noise_and_the_figure_draws(outcome):
    assert by_id(outcome, "noisy residual below the raw noise").passed
    from forcekit.report import draw_figure

    fig = draw_figure(outcome.figures[0])
    assert len(fig.axes) == 4


def test_registered_with_simulate_and_the_model_load_of_the_pen():
    from forcekit.multibody import irb2000_arm

    study = load_scenario("arm-tool-gravity")
    assert "simulate" in study.commands and "reproduce" in study.commands
    mass, cog, offset = model_tool_load(irb2000_arm(board=None, tool_mass_kg=0.25, pen_length_m=0.1))
    assert mass == pytest.approx(0.25)
    # the tip 0.1 m from the sensor, the pen's centre of gravity on its axis
    assert np.linalg.norm(offset) == pytest.approx(0.1)
    np.testing.assert_allclose(np.cross(cog, offset), 0.0, atol=1e-12)
    assert np.linalg.norm(cog) > 0.0


@pytest.mark.slow
def test_the_full_study_passes_with_the_tool_through_its_range():
    outcome = load_scenario("arm-tool-gravity").run()
    assert outcome.passed, [(c.id, c.value) for c in outcome.checks if c.failed]
    q = outcome.figures[0].data["q"]
    assert np.ptp(q[:, 2]) > 5.0            # joint 3 turned the pen through ~300 degrees
