"""The friction-7.2 scenario of the report."""

from __future__ import annotations

import pytest

from forcekit.studies._friction_study import FrictionStudy, torque_ramp
from forcekit.studies import list_scenarios, load_scenario


@pytest.fixture(scope="module")
def outcome(study_outcome):
    return study_outcome("friction-7.2")   # FrictionStudy(), as registered


def test_registered():
    assert "friction-7.2" in list_scenarios()
    assert isinstance(load_scenario("friction-7.2"), FrictionStudy)


def test_checks(outcome):
    by_id = {c.id: c for c in outcome.checks}
    assert outcome.passed and len(by_id) == 7
    # Fig 7.3: starts past 0.3 Nm, sticks below the 0.1 Nm sliding level (hysteresis)
    assert by_id["breakaway torque (Fig 7.3)"].value == pytest.approx(0.3, abs=4e-4)
    assert 0.08 < by_id["sticking torque (Fig 7.3)"].value < 0.1
    assert by_id["returns without friction (fig6.4)"].value <= 1e-3
    assert by_id["does not return with friction (fig6.7)"].value < 0


def test_torque_ramp():
    assert torque_ramp(0.0) == 0.0 and torque_ramp(5.0) == pytest.approx(0.4)
    assert torque_ramp(7.5) == pytest.approx(0.2) and torque_ramp(12.0) == 0.0


def test_figure(outcome):
    from forcekit.report import draw_figure

    fig = draw_figure(outcome.figures[0])
    assert len(fig.axes) == 4
