"""The chapter 7 studies: registered, their checks honest, their figures drawn."""

import pytest

from forcekit.report import draw_figure
from forcekit.studies import STUDIES, list_scenarios, load_scenario


def test_registered():
    for name in ("resolver-fig7.1-7.2", "friction-fig7.3"):
        assert name in STUDIES and name in list_scenarios()


def test_resolver_study_passes_and_draws():
    outcome = load_scenario("resolver-fig7.1-7.2").run()
    ids = {c.id: c for c in outcome.checks}
    assert {"a2 estimated", "b2 estimated", "ripple cut by compensation (Fig 7.1 vs 7.2)"} <= set(ids)
    assert all(c.outcome == "pass" for c in outcome.checks), [c for c in outcome.checks if not c.passed]
    assert ids["ripple cut by compensation (Fig 7.1 vs 7.2)"].value >= 5.0
    fig = draw_figure(outcome.figures[0])
    assert len(fig.axes) == 3


@pytest.mark.slow
def test_friction_study_passes_and_draws():
    outcome = load_scenario("friction-fig7.3").run()
    assert all(c.outcome == "pass" for c in outcome.checks), [c for c in outcome.checks if not c.passed]
    assert draw_figure(outcome.figures[0]).axes
