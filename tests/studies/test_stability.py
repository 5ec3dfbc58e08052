"""The stability scenarios of the report: sec. 5.4 (stability-5.4) and Fig 6.2 (popov-fig6.2)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from forcekit.report import check_record, draw_figure, figure_png
from forcekit.studies._stability import (THESIS_A1_BAR, THESIS_A2, PiecewiseQuadraticStudy, PopovStudy,
                                        StabilityOutcome)
from forcekit.studies import ScenarioOutcome, list_scenarios, load_scenario

PNG = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def pwq(study_outcome):
    return study_outcome("stability-5.4")


@pytest.fixture(scope="module")
def popov(study_outcome):
    return study_outcome("popov-fig6.2")


def test_registered():
    names = list_scenarios()
    assert "stability-5.4" in names and "popov-fig6.2" in names
    assert isinstance(load_scenario("stability-5.4"), PiecewiseQuadraticStudy)
    assert isinstance(load_scenario("popov-fig6.2"), PopovStudy)


# --- stability-5.4 ---------------------------------------------------------------------------

def test_every_printed_entry_is_a_passing_check(pwq):
    assert isinstance(pwq, ScenarioOutcome) and isinstance(pwq, StabilityOutcome)
    entries = [c for c in pwq.checks if c.id.startswith(("A1bar[", "A2["))]
    assert len(entries) == THESIS_A1_BAR.size + THESIS_A2.size == 61
    assert all(c.passed for c in entries), [c.id for c in entries if not c.passed]
    by_id = {c.id: c for c in entries}
    # sec. 5.4: A1 row 2 = [-11546, -22, 11476, 2, 7 | 105], row 5 = [-5, -1, 0, 0, 0 | 7.5];
    # A2(2,3) = 11406, A2(5,3) = -5
    assert by_id["A1bar[2,1]"].value == pytest.approx(-11546, abs=1e-9)
    assert by_id["A1bar[2,6]"].value == pytest.approx(105, abs=1e-9)
    assert by_id["A1bar[5,6]"].value == pytest.approx(7.5, abs=1e-9)
    assert by_id["A2[2,3]"].value == pytest.approx(11406, abs=1e-9)
    assert by_id["A2[5,3]"].value == pytest.approx(-5, abs=1e-9)
    assert all(c.tolerance == {"atol": 1e-9} for c in entries)


def test_a_wrong_entry_would_fail(pwq):
    # the checks compare, they do not just pass: perturb the printed matrix
    from forcekit.studies._stability import _entry_checks

    printed = THESIS_A2.copy()
    printed[1, 2] = 11476.0                      # the no-contact value where contact is expected
    computed = np.array([[c.value for c in pwq.checks if c.id == f"A2[{i + 1},{j + 1}]"][0]
                         for i in range(5) for j in range(5)]).reshape(5, 5)
    checks = _entry_checks("A2", "x", computed, printed, "test")
    assert [c.id for c in checks if not c.passed] == ["A2[2,3]"]


def test_certificate_found_and_verified(pwq):
    status = [c for c in pwq.checks if "certificate" in c.id]
    assert len(status) == 1 and status[0].passed and status[0].value == 1.0
    cert = pwq.details
    assert cert.verification.passed
    assert pwq.passed


def test_decay_rate_checks(pwq):
    by_id = {c.id: c for c in pwq.checks}
    ratio = by_id["certified decay rate near its bound"]
    assert ratio.passed and 0.97 <= ratio.value <= 1.0
    along = by_id["V(t) <= exp(-alpha t) V(0) along the trajectory from rest"]
    assert along.passed and along.value <= 1e-6
    assert "Largest certified decay rate" in pwq.notes


def test_cells_table_and_figure(pwq):
    rows = pwq.table()
    assert len(rows) == 2
    labels = {r["label"] for r in rows}
    assert labels == {"no contact", "contact"}
    for r in rows:
        assert np.asarray(r["A"]).shape == (5, 5) and len(r["a"]) == 5
    spec = pwq.figures[0]
    assert spec.stem == "stability-5.4" and spec.kind == "pwa-cells"
    assert figure_png(draw_figure(spec))[:8] == PNG
    assert "certificate" in pwq.notes
    json.dumps([check_record(c) for c in pwq.checks], allow_nan=False)


# --- popov-fig6.2 -----------------------------------------------------------------------------

def test_popov_checks(popov):
    by_id = {c.id: c for c in popov.checks}
    c = by_id["c = (l1 + l3)/K"]
    assert c.thesis == 0.005 and c.tolerance == {"rtol": 0.01} and c.passed
    margin = by_id["(c k)/kmax <= 0.1"]
    assert margin.tolerance == {"bound": 0.1} and margin.thesis is None and margin.passed
    assert margin.value == pytest.approx(popov.details.slope / popov.details.kmax)
    agree = by_id["kmax: sweep vs LMI"]
    assert agree.tolerance == {"bound": 0.01} and agree.passed and agree.value < 0.01
    assert popov.passed
    json.dumps([check_record(c) for c in popov.checks], allow_nan=False)


def test_popov_figure_in_the_thesis_style(popov):
    spec = popov.figures[0]
    assert spec.stem == "popov-fig6.2"
    fig = draw_figure(spec)
    assert fig.axes[0].get_title() == "Popov plot for ss(A-B*L,B,[0 0 1 0],0)"
    assert figure_png(fig)[:8] == PNG
    assert "kmax" in popov.notes
    quantities = [r["quantity"] for r in popov.table()]
    assert "circle criterion kmax" in quantities


def test_bound_check_fails_when_the_margin_is_small(preset):
    # k = 400 N/rad: c k = 2 is close to kmax (about 2.76): the bound check must fail
    out = PopovStudy(k=400.0).run()
    by_id = {c.id: c for c in out.checks}
    assert not by_id["(c k)/kmax <= 0.1"].passed and not out.passed


def test_lyapunov_function_decreases_along_the_flow(pwq):
    check = [c for c in pwq.checks if c.id == "V decreases along the trajectory from rest"][0]
    assert check.passed and check.value < 0
    traj = load_scenario("stability-5.4").trajectory(pwq.details.system, pwq.details)
    assert traj["x3"][-1] == pytest.approx(8.5, abs=1e-3)        # x_inf of (5.5)
    assert np.all(np.diff(traj["V"]) < 0)


def test_the_cover_of_1_500_and_the_bouncing_orbits(pwq):
    by_id = {c.id: c for c in pwq.checks}
    cover = by_id["every constant k in [1, 500] by pieces"]
    # declared not reproduced while no cover reaches 500; the reason names the single-k limit
    assert cover.status == "not-reproduced" and not cover.passed and cover.value < 500
    assert "at a single k the two-cell LMIs are certified at" in cover.reason
    stable = by_id["a stable bouncing orbit at k = 700 N/rad"]
    assert stable.passed and stable.value < 1.0
    fold = by_id["the bouncing orbits are born in a fold"]
    assert fold.passed and fold.value == 2.0
    none = by_id["no bouncing orbit found between the certified range and the fold"]
    assert none.passed and none.value == 0.0
    assert "Bouncing orbits: none found" in pwq.notes
