"""Robust piecewise quadratic certificates over a box of contact stiffness and damping."""

from __future__ import annotations

import json

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from forcekit import ParameterError
from forcekit.analysis import certify, certify_robust, contact_hurwitz_limit, max_certified_k, switching_witness

# the fixtures `model` (4.7), `pi_loop` (5.9) and `random_contact_loop` are in tests/analysis/conftest.py


def _contact_hurwitz_on_grid(loop, k_range, c_range, n=60):
    for k in np.linspace(*k_range, n):
        for c in np.linspace(*c_range, 4):
            assert np.max(np.linalg.eigvals(loop.contact_matrix(k, c)).real) < 0, (k, c)


def _converges(loop, k, c, rng, trials=2):
    """The normalised PWA flow from random states tends to the rest point."""
    s = loop.normalized(k, c)
    for _ in range(trials):
        x0 = rng.standard_normal(s.n) * 2.0
        sol = solve_ivp(lambda _, x: s.flow(x), (0.0, 25.0), x0, method="LSODA", rtol=1e-7,
                        atol=1e-9, max_step=0.02)
        assert np.linalg.norm(sol.y[:, -1]) < 0.05 * max(1.0, np.linalg.norm(x0))


def test_a_box_of_the_5_9_example_is_certified_and_verified(pi_loop):
    cert = certify_robust(pi_loop, (1.0, 40.0), (0.0, 0.2), refine=0)
    assert cert.certified, cert.reason
    assert cert.vertices == ((1.0, 0.0), (1.0, 0.2), (40.0, 0.0), (40.0, 0.2))
    ver = cert.verification
    assert ver.passed and len(ver.corners) == 4 and all(v.passed for v in ver.corners)
    assert len(ver.interior) > 0 and all(v.passed for _, _, v in ver.interior)
    assert ver.hurwitz_max_real < 0
    # the same V serves every corner: one P, one multiplier set per corner
    assert len(cert.U) == 4 and len(cert.P) == len(cert.systems[0].cells)
    json.dumps(cert.to_dict(), allow_nan=True)
    # a single stiffness gives what certify gives
    assert certify(pi_loop.normalized(40.0)).certified


def test_the_box_1_500_has_no_single_lyapunov_function(pi_loop):
    from scipy.linalg import expm

    cert = certify_robust(pi_loop, (1.0, 500.0))
    assert cert.status == "not certified"
    w = cert.witness
    assert w is not None and w.rate > 0
    # the witness, recomputed: the switched contact cells grow
    M = expm(pi_loop.contact_matrix(*w.second) * w.dwell[1]) @ expm(pi_loop.contact_matrix(*w.first) * w.dwell[0])
    assert np.max(np.abs(np.linalg.eigvals(M))) > 1.0
    assert "no single Lyapunov function" in cert.reason


def test_a_narrow_box_has_no_witness(pi_loop):
    assert switching_witness(pi_loop, pi_loop.vertices((100.0, 150.0))) is None


def test_past_the_hurwitz_limit_is_never_certified(pi_loop):
    limit = contact_hurwitz_limit(pi_loop, 1.0)
    assert 800 < limit < 900
    assert np.max(np.linalg.eigvals(pi_loop.contact_matrix(limit * 1.001)).real) > 0
    cert = certify_robust(pi_loop, (700.0, limit * 1.01))
    assert cert.status == "not certified" and "not Hurwitz" in cert.reason


def test_max_certified_k_lies_below_the_hurwitz_limit(pi_loop):
    search = max_certified_k(pi_loop, 1.0, k_upper=200.0, refine=0, rel_tol=0.05)
    assert search.certificate.certified
    assert 1.0 < search.k_max < search.k_failed <= 200.0
    assert search.k_failed <= search.k_max * 1.05 + 1e-9
    assert 800 < search.hurwitz_limit < 900
    assert not certify_robust(pi_loop, (1.0, search.k_failed), refine=0).certified


def test_a_cover_by_pieces_certifies_every_constant_stiffness(pi_loop):
    cert = certify_robust(pi_loop, (1.0, 200.0), refine=0, max_pieces=8)
    assert cert.certified, cert.reason
    assert len(cert.pieces) > 1 and cert.verification.passed
    ends = [p.k_range for p in cert.pieces]
    assert ends[0][0] == 1.0 and ends[-1][1] == 200.0
    assert all(a[1] == pytest.approx(b[0]) for a, b in zip(ends, ends[1:]))
    assert all(p.certified for p in cert.pieces)


@pytest.mark.parametrize("kwargs, text", [
    (dict(k_range=(5.0, 1.0)), "k_range"),
    (dict(k_range=(0.0, 1.0)), "k_range"),
    (dict(k_range=(1.0, 2.0), damping_range=(-1.0, 0.0)), "damping_range"),
    (dict(k_range=(1.0, 2.0), max_pieces=0), "max_pieces"),
    (dict(k_range=(1.0, 2.0), method="cubic"), "method"),
])
def test_bad_input_names_the_value(pi_loop, kwargs, text):
    with pytest.raises(ParameterError, match=text):
        certify_robust(pi_loop, **kwargs)


@pytest.mark.parametrize("cases", [pytest.param(8, id="8 cases"),
                                   pytest.param(30, id="30 cases", marks=pytest.mark.slow)])
def test_property_no_false_certificates(model, random_contact_loop, cases):
    """Random laws and intervals: a certificate means Hurwitz on the box and convergence; past
    the Hurwitz limit never a certificate."""
    rng = np.random.default_rng(13)
    certified = 0
    for case in range(cases):
        loop = random_contact_loop(rng, model)
        limit = contact_hurwitz_limit(loop, 0.5, k_upper=1e5)
        lo = float(10 ** rng.uniform(-0.3, 1.5))
        if rng.random() < 0.3 and np.isfinite(limit) and limit > lo:
            hi = float(limit * rng.uniform(1.0001, 1.5))          # past the limit
        else:
            hi = float(lo * 10 ** rng.uniform(0, 0.5))
        c_range = (0.0, float(rng.uniform(0, 0.3))) if rng.random() < 0.3 else (0.0, 0.0)
        cert = certify_robust(loop, (lo, hi), c_range, refine=0, verify_samples=400, seed=case)
        if np.isfinite(limit) and hi >= limit:
            assert not cert.certified, (case, lo, hi, limit)
        if cert.certified:
            certified += 1
            _contact_hurwitz_on_grid(loop, (lo, hi), c_range)
            _converges(loop, hi, c_range[1], rng, trials=1)
            _converges(loop, float(rng.uniform(lo, hi)), c_range[0], rng, trials=1)
    assert certified >= cases // 6          # the property is not vacuous


def test_one_stiffness_fails_where_the_loop_at_infinity_fails(pi_loop):
    """The two-cell LMIs imply those of the conewise loop at infinity: their limits coincide."""
    from forcekit.analysis import recession_feasible, recession_limit, recession_system

    rec = recession_system(pi_loop, 300.0)
    assert [c.label for c in rec.cells] == ["no contact", "contact"]
    assert all(np.allclose(c.a, 0.0) for c in rec.cells)
    lo, hi = recession_limit(pi_loop, 100.0, 500.0, rel_tol=1e-2)
    assert lo < hi <= 1.01 * lo
    # at infinity infeasible => the loop's own LMIs infeasible at that stiffness (no refinement)
    assert recession_feasible(pi_loop, hi) == "not certified"
    assert certify(pi_loop.normalized(hi), refine=0).status == "not certified"
    assert certify(pi_loop.normalized(lo), refine=0).certified
    # well inside the Hurwitz range of the contact cell: a limit of the method
    assert hi < 0.6 * contact_hurwitz_limit(pi_loop, 1.0)


@pytest.mark.slow
def test_the_loop_bounces_below_the_hurwitz_limit(pi_loop):
    """At k = 700 the contact cell is Hurwitz but the loop has a periodic bouncing orbit."""
    k = 700.0
    assert np.max(np.linalg.eigvals(pi_loop.contact_matrix(k)).real) < 0
    s = pi_loop.normalized(k)
    rng = np.random.default_rng(1)
    rng.standard_normal(5)
    x0 = rng.standard_normal(5) * [3, 90, 3, 90, 3]
    sol = solve_ivp(lambda _, x: s.flow(x), (0.0, 40.0), x0, method="LSODA", rtol=1e-9, atol=1e-11,
                    max_step=0.002)
    late = sol.t > 30.0
    # it keeps leaving the surface (xi_p < -1) and never settles
    assert np.min(sol.y[2, late]) < -1.0
    assert np.max(np.abs(sol.y[2, late])) > 2.0
    assert not certify_robust(pi_loop, (k, k)).certified
