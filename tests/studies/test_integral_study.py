"""The study "Fig 6.3 with integral action" (integral-fig6.3)."""

from __future__ import annotations

import json

import pytest

from forcekit.studies import STUDIES, load_scenario


@pytest.fixture(scope="module")
def outcome(study_outcome):
    return study_outcome("integral-fig6.3")   # IntegralActionStudy(), as registered


def test_registered_for_reproduce():
    assert "integral-fig6.3" in STUDIES


def test_every_check_passes_and_none_is_skipped(outcome):
    assert outcome.passed
    assert {c.outcome for c in outcome.checks} == {"pass"} and len(outcome.checks) == 15
    assert {c.status for c in outcome.checks[3:]} == {"consistency"}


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


# --- the certificates of issue item 5: robust, passivity, sampled -------------------------------

def _loop(outcome, lever_arm):
    from forcekit.analysis import contact_loop

    new = outcome.runs[1]
    return contact_loop(new.controller, load_scenario("fig6.3").runs[0].model, surface=-3.0, reference=0.0,
                        lever_arm=lever_arm)


def test_robust_range_holds_k_and_lies_below_the_hurwitz_limit(outcome):
    import numpy as np

    rows = [r for r in outcome.table() if r["certificate"] == "robust PWQ, continuous"]
    assert [r["lever_arm"] for r in rows] == [0.006, 0.0]          # the run's and the thesis' model
    for row in rows:
        search = outcome.details["robust"][row["lever_arm"]]
        cert = search.certificate
        assert cert.certified and cert.verification.passed
        assert cert.k_range == (1.0, search.k_max) and row["k_range"] == [1.0, search.k_max]
        assert 5.0 <= search.k_max < search.k_failed <= search.hurwitz_limit
        # the Hurwitz limit recomputed with NumPy: stable just below, not just above
        loop = _loop(outcome, row["lever_arm"])
        top = [np.linalg.eigvals(loop.contact_matrix(f * search.hurwitz_limit)).real.max() for f in (0.999, 1.001)]
        assert top[0] < 0 <= top[1]


def test_passivity_verdicts_agree_and_witnesses_destabilise(outcome):
    import numpy as np

    from forcekit.analysis import coupled_matrix

    for g, res in outcome.details["passivity"].items():
        assert res.agree and res.status == "not passive" and res.margin < 0
        assert res.witness is not None and res.witness.confirmed
        growth = np.linalg.eigvals(coupled_matrix(_loop(outcome, g), res.witness.environment)).real.max()
        assert growth > 0 and growth == pytest.approx(res.witness.growth_rate, rel=1e-6)


def test_sampled_refused_with_the_lever_arm_certified_without(outcome):
    import numpy as np

    sampled = outcome.details["sampled"]
    assert sampled["refused"].status == "not certified"
    assert "not piecewise affine" in sampled["refused"].reason
    assert sampled["at_k"].certified and sampled["at_k"].verification.passed
    limit, loop = sampled["range"], sampled["loop"]
    assert limit.certificate.certified and limit.certificate.k_range == (1.0, limit.certified_kmax)
    assert 5.0 <= limit.certified_kmax < limit.spectral_limit
    rho = [np.abs(np.linalg.eigvals(loop.contact_matrix(f * limit.spectral_limit))).max() for f in (0.999, 1.001)]
    assert rho[0] < 1.0 <= rho[1]
    rows = {r["lever_arm"]: r for r in outcome.table() if r["certificate"] == "sampled"}
    assert rows[0.006]["status"] == "not certified" and rows[0.0]["status"] == "certified"
    assert all(rows[0.0]["simulated"].values()) and len(rows[0.0]["simulated"]) == 2
    json.dumps(outcome.table(), allow_nan=False)


def test_a_run_without_lever_arm_is_studied_once():
    from types import SimpleNamespace

    from forcekit.studies._integral_study import IntegralActionStudy

    study = IntegralActionStudy()
    assert study.lever_arms(SimpleNamespace(contact=SimpleNamespace(lever_arm=0.006))) == (0.006, 0.0)
    assert study.lever_arms(SimpleNamespace(contact=SimpleNamespace(lever_arm=0.0))) == (0.0,)


def test_settles_detects_a_diverging_law():
    """The simulation check can fail: far above the spectral limit the sampled law does not settle."""
    from forcekit.analysis import sampled_contact_loop, spectral_radius_limit
    from forcekit.studies._integral_study import IntegralActionStudy

    study = IntegralActionStudy()
    spec = load_scenario("fig6.3").runs[0]
    law = study.law(spec)
    loop = sampled_contact_loop(law, spec.model, surface=-3.0, reference=0.0)
    k_bad = 2.0 * spectral_radius_limit(loop)
    assert study._settles(spec, law, loop, [5.0, k_bad]) == [True, False]
