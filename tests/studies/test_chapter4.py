"""The chapter-4 scenario: Henriksson 2000, sec. 4.2-4.5 reproduced on simulated experiments."""

from __future__ import annotations

import json

import numpy as np
import pytest

from forcekit.report import draw_figure, figure_png, reproduce
from forcekit.studies._chapter4 import (CH4_SENSOR, Chapter4Outcome, Chapter4Study,
                                       consistent_plant)
from forcekit.studies import ScenarioOutcome, list_scenarios, load_scenario

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def outcome(study_outcome):
    return study_outcome("ch4")


def test_registered_and_shaped_like_a_scenario():
    assert "ch4" in list_scenarios()
    s = load_scenario("ch4")
    assert isinstance(s, Chapter4Study) and s.run_count == 1
    assert "Henriksson" in s.source and "4.7" in s.source


def test_every_check_passes(outcome):
    assert isinstance(outcome, Chapter4Outcome) and isinstance(outcome, ScenarioOutcome)
    assert outcome.passed, [(c.id, c.value) for c in outcome.checks if not c.passed]
    ids = [c.id for c in outcome.checks]
    assert len(ids) == len(set(ids)) == 15          # 6 physical + 6 transfer + 3
    for name in ("J1", "J2", "k", "d", "D1", "D2", "K", "T", "zz", "wz", "zp", "wp"):
        assert any(i.startswith(f"grey-box {name} within 2 %") for i in ids), name
    assert any("ARMAX" in i for i in ids) and any("rank 6" in i for i in ids)
    for c in outcome.checks:
        assert c.scenario == "ch4" and c.tolerance and isinstance(c.value, float)
        assert c.thesis is not None or "bound" in c.tolerance or "min" in c.tolerance


def test_parameters_within_2_percent_and_fits(outcome):
    err = outcome.errors()
    assert max(abs(e) for e in err.values()) < 2.0, err
    assert outcome.validation_fit >= 90 and outcome.armax_fit >= 90
    rows = outcome.table()
    assert [r["parameter"] for r in rows][:6] == ["J1", "J2", "k", "d", "D1", "D2"]
    assert all(np.isfinite(r["estimate"]) for r in rows)


def test_the_plant_has_the_transfer_function_of_4_7(preset):
    plant = consistent_plant()
    assert plant.is_consistent() and not preset.is_consistent()
    a, b = plant.transfer_parameters(), preset.transfer_parameters()
    for n in ("K", "T", "zz", "wz", "zp", "wp"):
        assert getattr(a, n) == pytest.approx(getattr(b, n), rel=1e-9)


def test_experiments_follow_section_4_2(outcome):
    d = outcome.prbs_data
    assert d.Ts == 0.005 and d.N == 5000                       # 25 s at 5 ms
    assert np.max(np.abs(d.u)) == pytest.approx(0.6)          # torque within +-0.6 Nm
    s = outcome.step_data
    assert s.N * s.Ts == pytest.approx(4.0) and np.max(s.u) == pytest.approx(0.1)
    assert outcome.step_estimate.fit_percent > 90
    assert CH4_SENSOR.noise_std > 0


def test_seven_theta_form_reported_not_identifiable(outcome):
    ident = outcome.identifiability
    assert ident.rank == 6 and not ident.identifiable and ident.null_space.shape == (1, 7)
    check = next(c for c in outcome.checks if "rank 6" in c.id)
    assert check.value == 6.0 and "null direction" in check.source
    assert "th6/th2" in outcome.notes and "null direction" in outcome.notes


def test_figures_render(outcome):
    stems = [spec.stem for spec in outcome.figures]
    assert stems[0] == "ch4" and {"ch4-step", "ch4-prbs", "ch4-bode", "ch4-pzmap"} <= set(stems)
    for spec in outcome.figures:
        assert figure_png(draw_figure(spec))[:8] == PNG_MAGIC


def test_reproduce_writes_the_chapter(tmp_path, outcome):
    summary = reproduce(tmp_path, scenarios=[Chapter4Study(ripple_sensor=None)], progress=False)
    assert summary.passed
    doc = json.loads((tmp_path / "results.json").read_text())
    assert len(doc["checks"]) == 15 and doc["scenarios"][0]["name"] == "ch4"
    assert (tmp_path / "ch4.png").read_bytes()[:8] == PNG_MAGIC
