"""The study "Fig 6.3 with integral action" (integral-fig6.3)."""

from __future__ import annotations

import json

import pytest

from forcekit.studies import STUDIES, load_scenario


@pytest.fixture(scope="module")
def outcome():
    return load_scenario("integral-fig6.3").run()


def test_registered_for_reproduce():
    assert "integral-fig6.3" in STUDIES


def test_every_check_passes_and_none_is_skipped(outcome):
    assert outcome.passed
    assert {c.outcome for c in outcome.checks} == {"pass"} and len(outcome.checks) == 5


def test_offset_removed_beside_today(outcome):
    today, new = outcome.runs
    x_inf, F_inf = new.predicted["x_inf"], new.predicted["F_inf"]
    assert (x_inf, F_inf) == pytest.approx((-0.75, 11.25), rel=1e-12)   # sec. 6.3, (5.5)-(5.6)
    assert abs(new.result.x[-1, 2] - x_inf) <= 0.005 * abs(x_inf)
    assert abs(new.result.force[-1] - F_inf) <= 0.005 * F_inf
    # today's law rests where its closed-loop model says, far from the designed point
    assert today.result.x[-1, 2] == pytest.approx(today.predicted["x_inf"], abs=1e-4)
    assert abs(today.result.x[-1, 2] - x_inf) > 0.1 * abs(x_inf)
    # both runs are the same experiment: start, screen and reference
    assert today.result.x[0].tolist() == new.result.x[0].tolist()


def test_certificate_is_verified(outcome):
    cert = outcome.certificate
    assert cert.status == "certified" and cert.verification.passed
    assert cert.system.n == 9


def test_figure_shows_both_runs_and_results_are_json(outcome):
    from forcekit.report import run_record  # the record results.json holds

    (fig,) = outcome.figures
    assert fig.stem == "integral-fig6.3" and fig.kind == "runs" and len(fig.data["runs"]) == 2
    text = json.dumps([run_record(r) for r in outcome.runs], allow_nan=False)
    assert "observer-integral-impedance" in text
