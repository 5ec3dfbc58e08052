"""Robust certificates by a piecewise polynomial Lyapunov function (sum of squares)."""

import json

import numpy as np
import pytest

from forcekit._core.errors import ParameterError
from forcekit.analysis import certify, certify_robust, contact_hurwitz_limit
from forcekit.analysis._polynomials import Monomials, exponents
from forcekit.analysis._sos import sample_points, sampled_decrease, solve_sos, check_identities

# the fixtures `model` (4.7), `pi_loop` (5.9) and `random_contact_loop` are in tests/analysis/conftest.py


@pytest.fixture(scope="module")
def quartic_500(pi_loop):
    """The quartic certificate of (5.9) at k = 500 N/rad (one corner)."""
    return certify_robust(pi_loop, (500.0, 500.0), method="polynomial", degree=4, verify_samples=600)


def test_coefficient_maps_agree_with_evaluation():
    """The Lie-derivative and Gram maps against direct evaluation at random points."""
    rng = np.random.default_rng(0)
    n = 3
    mon = Monomials(n, 4)
    coef = rng.standard_normal(len(mon))
    A, a = rng.standard_normal((n, n)), rng.standard_normal(n)
    Y = rng.standard_normal((50, n))
    lie = mon.lie_map(A, a) @ coef
    grad = mon.gradients(coef, Y)
    assert np.allclose(mon.values(lie, Y), np.sum(grad * (Y @ A.T + a), axis=1), rtol=1e-10, atol=1e-10)
    # gradient against central differences
    h = 1e-6
    fd = np.stack([(mon.values(coef, Y + h * e) - mon.values(coef, Y - h * e)) / (2 * h) for e in np.eye(n)],
                  axis=1)
    assert np.allclose(grad, fd, rtol=1e-6, atol=1e-6)
    basis = exponents(n, 2)
    Q = rng.standard_normal((len(basis), len(basis)))
    Z = np.stack([np.prod(Y ** np.array(b), axis=1) for b in basis], axis=1)
    assert np.allclose(mon.values(mon.gram_map(basis) @ Q.reshape(-1), Y), np.einsum("ni,ij,nj->n", Z, Q, Z))


def test_quartic_certifies_k_500_where_quadratic_functions_fail(pi_loop, quartic_500):
    """Issue 13: at k = 500 N/rad the two-cell PWQ LMIs are infeasible; a quartic V is found and verified."""
    assert certify(pi_loop.normalized(500.0), refine=0).status == "not certified"
    cert = quartic_500
    assert cert.certified and cert.method == "polynomial", cert.reason
    ver = cert.verification
    assert ver.passed and ver.hurwitz_max_real < 0
    assert ver.trajectories > 0 and ver.trajectory_rise < 0
    corner = ver.corners[0]
    assert corner.sampled_V_min > 0 and corner.sampled_dV_max < 0 and corner.continuity_error < 1e-9
    # every SOS identity's Gram matrix, residual absorbed, clears its threshold
    sos = {k: r for k, r in corner.lmi_eigenvalues.items() if "SOS" in k}
    assert len(sos) == 4 and all(r["eigenvalues"][0] > r["threshold"] > 0 for r in sos.values())
    assert cert.margin > 0
    doc = json.loads(json.dumps(cert.to_dict(), allow_nan=False))
    assert doc["polynomial"]["degree"] == 4 and doc["method"] == "polynomial"


def test_the_check_can_fail(pi_loop, quartic_500):
    """A V with its free-space quartic terms flipped is negative far out: the sampled check says so."""
    V = quartic_500.polynomial
    free = [i for i, label in enumerate(V.labels) if label != "contact"][0]
    quartic = V.exponents.sum(axis=1) == 4
    coefs = list(V.coefficients)
    coefs[free] = np.where(quartic, -coefs[free], coefs[free])
    import dataclasses

    bad = dataclasses.replace(V, coefficients=tuple(coefs))
    Y = sample_points(pi_loop.n, 2000, np.random.default_rng(1))
    vmin, _, cont = sampled_decrease(bad, pi_loop.normalized(500.0), Y)
    assert vmin < 0 and cont > 1e-6


def test_no_certificate_where_the_contact_cell_is_not_hurwitz(pi_loop):
    """By construction: the identities force A^T P + P A < 0 for V's quadratic part P at the rest
    point, so the SOS program (posed directly, without the Hurwitz pre-check) has no verified solution."""
    limit = contact_hurwitz_limit(pi_loop, 1.0)
    system = pi_loop.normalized(1.05 * limit)
    outcome, data = solve_sos([system], 4, "CLARABEL")
    if outcome == "feasible":       # a solver's point must then fail the independent check
        records = check_identities(data["V"], data["program"], data["Q"], data["S"])
        assert not all(r["passed"] for r in records.values())


@pytest.mark.parametrize("cases", [pytest.param(6, id="6 cases"),
                                   pytest.param(40, id="40 cases", marks=pytest.mark.slow)])
def test_property_an_upper_end_past_the_hurwitz_limit_is_never_certified(model, random_contact_loop, cases):
    """Random laws (P, PI, observer) and intervals whose upper end makes the contact cell non-Hurwitz."""
    rng = np.random.default_rng(16)
    tried = 0
    for case in range(cases):
        loop = random_contact_loop(rng, model)
        limit = contact_hurwitz_limit(loop, 0.5, k_upper=1e5)
        if not np.isfinite(limit) or limit <= 0.5:
            continue
        lo = float(rng.uniform(0.5, limit))
        hi = float(limit * rng.uniform(1.0001, 1.5))
        cert = certify_robust(loop, (lo, hi), method="polynomial", max_pieces=int(rng.integers(1, 4)),
                              verify_samples=200, seed=case)
        assert not cert.certified, (case, lo, hi, limit)
        tried += 1
    assert tried >= cases // 2        # the property is not vacuous


@pytest.mark.parametrize("kwargs, text", [
    (dict(degree=3), "degree"),
    (dict(degree=True), "degree"),
    (dict(damping_range=(0.0, 0.1)), "damping_range"),
    (dict(planes=[[0, 0, 0, 1, 0, 0.5]]), "planes"),
])
def test_bad_input_names_the_value(pi_loop, kwargs, text):
    with pytest.raises(ParameterError, match=text):
        certify_robust(pi_loop, (1.0, 2.0), method="polynomial", **kwargs)


def test_cli_polynomial_json_and_bad_input():
    from typer.testing import CliRunner

    from forcekit.cli import app

    base = ["certify", "pwq", "--controller", "pi", "--Kc", "0.02", "--Ti", "2", "--stiffness", "5",
            "--damping", "1", "--xc", "7", "--xr", "10"]
    r = CliRunner().invoke(app, base + ["--k-range", "5", "5", "--method", "polynomial", "--degree", "2",
                                        "--json"])
    assert r.exit_code == 0, r.output
    doc = json.loads(r.stdout)
    assert doc["status"] == "certified" and doc["method"] == "polynomial" and doc["k_range"] == [5.0, 5.0]
    assert doc["verified"]["passed"] and doc["polynomial"][0]["degree"] == 2
    for extra, text in ((["--method", "polynomial"], "--k-range"),
                        (["--k-range", "5", "5", "--degree", "4"], "--degree"),
                        (["--k-range", "5", "5", "--method", "polynomial", "--degree", "5"], "degree")):
        r = CliRunner().invoke(app, base + extra)
        assert r.exit_code == 2 and text in r.output, (extra, r.output)


@pytest.mark.slow
def test_an_interval_by_one_quartic(pi_loop):
    """One quartic V for k in [450, 500] (both corners, inside, trajectories)."""
    cert = certify_robust(pi_loop, (450.0, 500.0), method="polynomial", verify_samples=400)
    assert cert.certified, cert.reason
    assert len(cert.verification.corners) == 2 and cert.verification.interior


@pytest.mark.slow
def test_cover_of_1_500_by_quartics(pi_loop):
    """Issue 13's (5.9) bullet: every constant k in [1, 500] certified, by pieces with one quartic each
    (no single function exists for [1, 500]: a switching between its ends diverges)."""
    single = certify_robust(pi_loop, (1.0, 500.0), method="polynomial")
    assert not single.certified and single.witness is not None
    cert = certify_robust(pi_loop, (1.0, 500.0), method="polynomial", max_pieces=16)
    assert cert.certified, cert.reason
    assert cert.pieces[0].k_range[0] == 1.0 and cert.pieces[-1].k_range[1] == 500.0
    for a, b in zip(cert.pieces, cert.pieces[1:]):
        assert a.k_range[1] == b.k_range[0] and a.polynomial is not None
    assert cert.verification.passed and cert.verification.trajectories > 0


def test_the_report_check_by_quartics(study_outcome):
    """stability-5.4's check: [1, 500] covered by quartic functions, the earlier checks as they were."""
    by_id = {c.id: c for c in study_outcome("stability-5.4").checks}
    check = by_id["robust over k in [1, 500] by quartic Lyapunov functions"]
    assert check.passed and check.status == "consistency" and check.value == 500.0
    assert "pieces cover the box" in check.reason
    assert not by_id["one Lyapunov function for k in [1, 500]"].passed      # no single function exists
    assert by_id["every constant k in [1, 500] by pieces"].status == "not-reproduced"   # PWQ: unchanged
