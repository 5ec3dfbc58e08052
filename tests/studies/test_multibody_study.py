"""The multibody-2d scenario of the report."""

from __future__ import annotations

import pytest

from forcekit.studies._multibody_study import STIFFNESSES, MultibodyStudy
from forcekit.studies import list_scenarios, load_scenario


@pytest.fixture(scope="module")
def outcome(study_outcome):
    return study_outcome("multibody-2d")   # MultibodyStudy(), as registered


def test_registered():
    assert "multibody-2d" in list_scenarios()
    assert isinstance(load_scenario("multibody-2d"), MultibodyStudy)


def test_thesis_equilibria_in_two_dimensions(outcome):
    assert outcome.passed and len(outcome.checks) == 3 * len(STIFFNESSES)
    x = {c.run: c for c in outcome.checks if c.id.startswith("x_inf")}
    # (5.5) with k = 2000 N/m, xc = 0.6 m, xr = 0.65 m: x_inf = 0.6 + 0.05 K / (K + 2000)
    for K in STIFFNESSES:
        assert x[f"K = {K:g} N/m"].thesis == pytest.approx(0.6 + 0.05 * K / (K + 2000.0), rel=1e-12)
    # stiffer impedance, deeper push: the ordering of (5.5)
    values = [x[f"K = {K:g} N/m"].value for K in STIFFNESSES]
    assert values == sorted(values)


def test_figure(outcome):
    from forcekit.report import draw_figure

    fig = draw_figure(outcome.figures[0])
    assert len(fig.axes) == 2 and "multibody-2d" == outcome.figures[0].stem
