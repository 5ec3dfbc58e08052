"""Lyapunov certificates by LMIs: Johansson 1999, Thm 4.1; thesis sec. 5.4 and Appendix A."""

from __future__ import annotations

import json

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st
from scipy.integrate import solve_ivp

from forcekit import ParameterError
from forcekit.analysis import (
    Cell,
    Certificate,
    PiecewiseAffineSystem,
    Verification,
    certify,
    impedance_pwa,
    max_decay_rate,
)
from forcekit.analysis import _lmi_problem
from forcekit.analysis._lmi_matrices import lmi_structure
from forcekit.analysis._verify import verify
from forcekit.models import irb2000_joint1

EXAMPLE = dict(Kc=0.02, K=5.0, D=1.0, k=5.0, xc=7.0, xr=10.0)


@pytest.fixture(scope="module")
def pi_example():
    """The worked example of thesis sec. 5.4 (PI, Ti = 2)."""
    return impedance_pwa(irb2000_joint1(), controller="pi", Ti=2.0, **EXAMPLE)


@pytest.fixture(scope="module")
def pi_certificate(pi_example):
    return certify(pi_example, "piecewise")


# --- the thesis' example -------------------------------------------------------------

def test_piecewise_certificate_of_the_worked_example(pi_example, pi_certificate):
    # Sec. 5.4: PWLTOOL's pqstab found a piecewise quadratic V (P1 6x6 on the no-contact
    # cell, P2 5x5 on the contact cell, which holds the origin).
    c = pi_certificate
    assert isinstance(c, Certificate) and c.status == "certified" and c.certified
    assert c.method == "piecewise" and c.refinements == 0 and c.system is pi_example
    assert [P.shape for P in c.P] == [(6, 6), (5, 5)]
    v = c.verification
    assert isinstance(v, Verification) and v.passed
    assert all(rec["passed"] for rec in v.lmi_eigenvalues.values())
    assert len(v.lmi_eigenvalues) == 4      # V > 0 and dV/dt < 0 on both cells
    assert v.sampled_V_min > 0 and v.sampled_dV_max < 0 and v.continuity_error < 1e-9
    assert v.samples >= 2000
    assert c.margin > 10 * v.tolerance
    assert c.solver["name"] == "CLARABEL" and c.solver["status"] == "optimal"
    # continuity by construction: P1 - blkdiag(P2, 0) = h t^T + t h^T, h = [e3; 1.5]
    h = np.array([0, 0, 1, 0, 0, 1.5])
    Dlt = c.P[0].copy()
    Dlt[:5, :5] -= c.P[1]
    t = Dlt[:, 2] - h * Dlt[2, 2] / 2        # h.h-free recovery: Dlt e3 = t + h t3, t3 = Dlt33/2
    np.testing.assert_allclose(Dlt, np.outer(h, t) + np.outer(t, h), atol=1e-9 * np.abs(c.P[0]).max())


def test_published_pwltool_matrices_have_the_same_continuity_structure():
    # The P1, P2 printed in sec. 5.4 (4 decimals).  PWLTOOL's continuity matrices give
    # P1 - blkdiag(P2, 0) = h t^T + t h^T with h the switching plane [0 0 1 0 0 1.5]: the
    # structure our F_i = [s_i h; I] produce.  (The printed digits are too few to re-check
    # the decrease LMI of P2: its largest eigenvalue comes out at +0.06 from rounding.)
    P1 = np.array([[24.2613, 0.8004, -8.9434, 1.0915, -3.0902, -1.1005],
                   [0.8004, 0.1304, 0.1852, 0.1765, -0.7585, 0.2442],
                   [-8.9434, 0.1852, 26.9665, 0.2526, -6.8410, -5.6143],
                   [1.0915, 0.1765, 0.2526, 0.2426, -1.0310, 0.3261],
                   [-3.0902, -0.7585, -6.8410, -1.0310, 10.8290, -0.0795],
                   [-1.1005, 0.2442, -5.6143, 0.3261, -0.0795, -8.5988]])
    P2 = np.array([[24.2613, 0.8004, -8.2098, 1.0915, -3.0902],
                   [0.8004, 0.1304, 0.0224, 0.1765, -0.7585],
                   [-8.2098, 0.0224, 30.6306, 0.0352, -6.7880],
                   [1.0915, 0.1765, 0.0352, 0.2426, -1.0310],
                   [-3.0902, -0.7585, -6.7880, -1.0310, 10.8290]])
    h = np.array([0, 0, 1, 0, 0, 1.5])
    Dlt = P1.copy()
    Dlt[:5, :5] -= P2
    t = Dlt[:, 2] - h * Dlt[2, 2] / 2
    np.testing.assert_allclose(Dlt, np.outer(h, t) + np.outer(t, h), atol=2e-4)
    assert np.linalg.eigvalsh(P2)[0] > 0


def test_quadratic_certificate_of_the_worked_example(pi_example):
    # PWLTOOL's qstab (B.3 with global = 1): the thesis reports the piecewise function
    # only; a global quadratic one also exists for this example.
    c = certify(pi_example, "quadratic")
    assert c.status == "certified" and c.verification.passed and c.T is None
    np.testing.assert_array_equal(c.P[0][:5, :5], c.P[1])       # one P for both cells
    assert not np.any(c.P[0][5]) and not np.any(c.P[0][:, 5])


@pytest.mark.parametrize("method", ["piecewise", "quadratic"])
def test_p_controller_example_is_certified(method):
    s = impedance_pwa(irb2000_joint1(), controller="p", **EXAMPLE)
    assert certify(s, method).status == "certified"


def test_certificate_without_scaling_agrees(pi_example):
    c = certify(pi_example, "piecewise", scaling=False)
    assert c.status == "certified"
    np.testing.assert_array_equal(c.scaling, np.ones(6))


def test_v_decreases_along_the_simulated_step_of_sec_5_5(pi_certificate, pi_example):
    # two implementations: the certificate against an ODE solver on the same vector field;
    # start at rest at 0 rad, i.e. x~(0) = [-x_inf, 0, -x_inf, 0, 0] (B.3, x0)
    x0 = np.array([-8.5, 0, -8.5, 0, 0])
    sol = solve_ivp(lambda t, x: pi_example.flow(x), (0, 60), x0, method="LSODA",
                    rtol=1e-9, atol=1e-11, dense_output=True)
    assert sol.success
    X = sol.sol(np.linspace(0, 60, 3001)).T
    V = pi_certificate.value(X)
    assert np.all(np.isfinite(V)) and V[0] > 0
    assert np.all(np.diff(V) <= 1e-9 * V[0])
    assert V[-1] < 1e-3 * V[0] and np.abs(X[-1]).max() < 0.05 * 8.5


def test_to_dict_is_json_friendly(pi_certificate):
    d = json.loads(json.dumps(pi_certificate.to_dict()))
    assert d["status"] == "certified" and d["method"] == "piecewise"
    np.testing.assert_array_equal(np.array(d["P"][1]), pi_certificate.P[1])
    assert d["verification"]["passed"] is True
    assert PiecewiseAffineSystem.from_dict(d["system"]).to_dict() == pi_certificate.system.to_dict()


# --- textbook examples: no global quadratic function, a piecewise one ------------------

def _rot(t):
    return np.array([[np.cos(t), -np.sin(t)], [np.sin(t), np.cos(t)]])


def _spiral(a, b, eps, t1=np.pi / 4, t2=-np.pi / 4):
    """Four quadrant cells; in Q1/Q3 the field of an elliptic spiral with its long axis at
    angle t1, in Q2/Q4 at angle t2: A(t) = R(t) [[0, a], [-b, 0]] R(t)^T - eps I.

    A switched spiral of the kind used to show piecewise quadratic functions at work
    (Johansson & Rantzer, IEEE TAC 43(4), 1998; Johansson 1999).  The published numbers
    are not reproduced: this instance is built so that its properties can be proved, and
    the tests below prove them.
    """
    Ar = np.array([[0.0, a], [-b, 0.0]])
    A1 = _rot(t1) @ Ar @ _rot(t1).T - eps * np.eye(2)
    A2 = _rot(t2) @ Ar @ _rot(t2).T - eps * np.eye(2)
    s = PiecewiseAffineSystem.from_hyperplanes(
        [[1, 0, 0], [0, 1, 0]], {(1, 1): A1, (-1, 1): A2, (-1, -1): A1, (1, -1): A2})
    return s, A1, A2


A_SP, B_SP, EPS_SP = 4.0, 1.0, 0.1


def test_spiral_is_stable_with_an_explicit_piecewise_quadratic_function():
    s, A1, A2 = _spiral(A_SP, B_SP, EPS_SP)
    # V_i = x^T P_i x with P_i = R diag(b, a) R^T, the invariant of the undamped spiral:
    # A_i^T P_i + P_i A_i = -2 eps P_i, and P1 - P2 has a zero diagonal, so V is continuous
    # across both axes.  Hence V' = -2 eps V: exponential stability, proved.
    P1 = _rot(np.pi / 4) @ np.diag([B_SP, A_SP]) @ _rot(np.pi / 4).T
    P2 = _rot(-np.pi / 4) @ np.diag([B_SP, A_SP]) @ _rot(-np.pi / 4).T
    np.testing.assert_allclose(A1.T @ P1 + P1 @ A1, -2 * EPS_SP * P1, atol=1e-12)
    np.testing.assert_allclose(A2.T @ P2 + P2 @ A2, -2 * EPS_SP * P2, atol=1e-12)
    np.testing.assert_allclose(np.diag(P1 - P2), 0, atol=1e-12)
    # the independent verifier accepts this analytic certificate (U = W = 0) ...
    st_ = lmi_structure(s)
    P = [P1, P2, P1, P2]
    Z = [np.zeros((2, 2))] * 4
    assert verify(s, P, Z, Z, st_.E, np.ones(3)).passed
    # ... and rejects it with the cells' functions swapped
    assert not verify(s, [P2, P1, P2, P1], Z, Z, st_.E, np.ones(3)).passed
    # simulation: |x| decays at least like e^{-eps t} times sqrt(cond P)
    sol = solve_ivp(lambda t, x: s.flow(x), (0, 20), [1.0, 0.3], rtol=1e-8, atol=1e-11)
    r = np.linalg.norm(sol.y[:, -1])
    assert r < 1.001 * np.sqrt(A_SP / B_SP) * np.exp(-EPS_SP * 20) * np.linalg.norm([1.0, 0.3])


def test_spiral_has_no_global_quadratic_lyapunov_function():
    s, A1, A2 = _spiral(A_SP, B_SP, EPS_SP)
    # Proof: for every symmetric P,
    #   e2^T (A1^T P + P A1) e2 + e1^T (A2^T P + P A2) e1 = (a - b - 2 eps) tr P,
    # and e2 lies in the closure of Q1 (field A1), e1 in that of Q4 (field A2).  For P > 0
    # and a > b + 2 eps the sum is > 0, so V = x^T P x grows somewhere in Q1 or Q4.
    rng = np.random.default_rng(1)
    e1, e2 = np.eye(2)
    for _ in range(20):
        M = rng.normal(size=(2, 2))
        P = M + M.T
        lhs = e2 @ (A1.T @ P + P @ A1) @ e2 + e1 @ (A2.T @ P + P @ A2) @ e1
        assert lhs == pytest.approx((A_SP - B_SP - 2 * EPS_SP) * np.trace(P), rel=1e-12, abs=1e-12)
    # so the qstab LMIs must be infeasible, with any partition refinement ...
    q = certify(s, "quadratic")
    assert q.status == "not certified" and not q.P
    assert q.solver["status"] in ("infeasible", "infeasible_inaccurate")
    # ... while pqstab finds and verifies a piecewise quadratic function on the quadrants
    p = certify(s, "piecewise")
    assert p.status == "certified" and p.refinements == 0 and p.verification.passed


def test_spiral_with_growth_is_never_certified():
    s, *_ = _spiral(A_SP, B_SP, -0.05)      # V' = +0.1 V: unstable
    for method in ("quadratic", "piecewise"):
        assert certify(s, method).status != "certified"


def test_quadratic_method_succeeds_when_a_quadratic_function_exists():
    # Spirals with the long axis of x2 in Q1/Q3 and of x1 in Q2/Q4: |x|^2 decreases,
    # V' = -0.2 |x|^2 - 18 x1 x2 (A1) and -0.2 |x|^2 + 18 x1 x2 (A2) on their cells.
    A1 = np.array([[-0.1, 1.0], [-10.0, -0.1]])
    A2 = np.array([[-0.1, 10.0], [-1.0, -0.1]])
    s = PiecewiseAffineSystem.from_hyperplanes(
        [[1, 0, 0], [0, 1, 0]], {(1, 1): A1, (-1, 1): A2, (-1, -1): A1, (1, -1): A2})
    assert certify(s, "quadratic").status == "certified"


def test_refinement_finds_a_function_the_partition_alone_does_not():
    s, *_ = _spiral(4.0, 1.0, 0.2, t1=np.pi / 4, t2=7 * np.pi / 8)
    c0 = certify(s, "piecewise", refine=0)
    assert c0.status == "not certified" and c0.refinements == 0
    c = certify(s, "piecewise", refine=2)
    assert c.status == "certified" and c.refinements == 1
    assert len(c.system.cells) == 6 and c.system.hyperplanes.shape == (3, 3)
    assert any("refinement 1" in n for n in c.notes)
    # the certificate is for the refined partition, same vector field
    x = np.array([-0.3, 0.7])
    np.testing.assert_allclose(c.system.flow(x), s.flow(x))


# --- unstable configurations are never certified -------------------------------------

@settings(max_examples=25, deadline=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])
@given(Kc=st.floats(0.005, 0.5), K=st.floats(0.5, 100), D=st.floats(0, 3), k=st.floats(0.5, 100),
       Ti=st.one_of(st.none(), st.floats(0.2, 10)))
def test_non_hurwitz_contact_cell_is_never_certified(Kc, K, D, k, Ti):
    # Raise Kc until the contact cell (which holds the equilibrium in its interior) has a
    # matrix with an eigenvalue in the closed right half-plane: the loop is then not
    # asymptotically stable, so no method may report 'certified'.  Doubling stops at the
    # first unstable gain, so many cases lie just past the stability boundary.  (With
    # enough damping some loops stay stable at any gain: those draws are rejected.)
    model = irb2000_joint1()
    for _ in range(40):
        s = impedance_pwa(model, controller="p" if Ti is None else "pi", Kc=Kc, K=K, D=D, k=k,
                          xc=7.0, xr=10.0, Ti=Ti)
        if np.linalg.eigvals(s.cells[1].A).real.max() >= 0:
            break
        Kc *= 1.5
    assume(np.linalg.eigvals(s.cells[1].A).real.max() >= 0)
    for method in ("quadratic", "piecewise"):
        c = certify(s, method, verify_samples=500)
        assert c.status in ("not certified", "numerical trouble"), (method, c.status)
        assert not c.certified


# --- decay rates -----------------------------------------------------------------------

def test_decay_rate_of_the_worked_example_is_below_the_contact_cells_bound(pi_example):
    # The contact cell holds the equilibrium in its interior: near it V is one quadratic
    # form, so dV/dt <= -alpha V needs alpha < -2 max Re eig(A_contact).
    bound = -2 * np.linalg.eigvals(pi_example.cells[1].A).real.max()
    r = max_decay_rate(pi_example)
    assert r.certified and r.certificate.decay_rate == r.alpha
    assert 0.97 * bound <= r.alpha < r.alpha_failed <= bound * (1 + 1e-12)
    assert r.certificate.verification.passed and r.certificate.verification.decay_rate == r.alpha
    c = certify(pi_example, decay_rate=1.001 * bound)
    assert c.status == "not certified" and c.solver["status"] == "not solved"
    assert "no such Lyapunov function" in c.notes[0]
    assert json.loads(json.dumps(r.to_dict()))["alpha"] == r.alpha


def test_decay_rate_is_verified_not_trusted(pi_example):
    c = certify(pi_example, decay_rate=0.5)
    assert c.certified
    P, U, W, E, d = list(c.P), list(c.U), list(c.W), list(c.E), c.scaling
    assert verify(pi_example, P, U, W, E, d, decay_rate=0.5).passed
    v = verify(pi_example, P, U, W, E, d, decay_rate=1.2)     # beyond the provable bound
    assert not v.passed
    assert any("dV/dt < -1.2 V" in k and not r["passed"] for k, r in v.lmi_eigenvalues.items())


def test_search_without_a_certificate_at_zero():
    unstable, *_ = _spiral(A_SP, B_SP, -0.05)             # V' = +0.1 V (see below)
    r = max_decay_rate(unstable)
    assert not r.certified and np.isnan(r.alpha) and r.solves == 1


@pytest.mark.parametrize("kwargs, text", [
    ({"decay_rate": -0.1}, "decay_rate"), ({"decay_rate": float("nan")}, "decay_rate"),
    ({"decay_rate": True}, "decay_rate"), ({"decay_rate": "1"}, "decay_rate"),
])
def test_bad_decay_rate_is_a_parameter_error(pi_example, kwargs, text):
    with pytest.raises(ParameterError, match=text):
        certify(pi_example, **kwargs)


@pytest.mark.parametrize("kwargs, text", [
    ({"rtol": 0}, "rtol"), ({"rtol": 1.5}, "rtol"), ({"max_solves": 1}, "max_solves"),
    ({"decay_rate": 0.1}, "decay_rate"),
])
def test_bad_decay_rate_search_is_a_parameter_error(pi_example, kwargs, text):
    with pytest.raises(ParameterError, match=text):
        max_decay_rate(pi_example, **kwargs)


# --- the verifier catches bad certificates --------------------------------------------

def _parts(cert):
    return list(cert.P), list(cert.U), list(cert.W), list(cert.E), cert.scaling


def test_verification_rejects_tampered_matrices(pi_certificate, pi_example):
    P, U, W, E, d = _parts(pi_certificate)
    good = verify(pi_example, P, U, W, E, d)
    assert good.passed
    for name, rec in good.lmi_eigenvalues.items():
        ev, thr = np.array(rec["eigenvalues"]), rec["threshold"]
        assert rec["passed"] and thr > 0
        assert (ev.min() > thr) if rec["sense"] == "> 0" else (ev.max() < -thr), name
    bad = [P[0], -P[1]]                                   # V < 0 on the contact cell
    v = verify(pi_example, bad, U, W, E, d)
    assert not v.passed
    rec = v.lmi_eigenvalues["cell 1 (contact): V > 0"]
    assert not rec["passed"] and rec["eigenvalues"][0] < 0
    assert not v.lmi_eigenvalues["cell 1 (contact): dV/dt < 0"]["passed"]
    # negative S-procedure multipliers are not accepted: they are clipped to 0 first
    Uneg = [U[0].copy(), U[1]]
    Uneg[0][0, 1] = Uneg[0][1, 0] = -10.0 * (1.0 + np.abs(U[0]).max())
    v = verify(pi_example, P, Uneg, W, E, d)
    assert any("clipped" in n for n in v.notes)
    bad = [P[0].copy(), P[1]]
    bad[0][5, 5] += 1e-3 * abs(P[0][5, 5])                # breaks continuity across the plane
    v = verify(pi_example, bad, U, W, E, d)
    assert not v.passed and v.continuity_error > 1e-6
    wrongE = [-E[0], E[1]]                                # not a cell bounding
    assert not verify(pi_example, P, U, W, wrongE, d).passed


# --- bad input and solver failures -------------------------------------------------

def test_bad_arguments_are_parameter_errors(pi_example):
    with pytest.raises(ParameterError, match="PiecewiseAffineSystem"):
        certify("system")
    with pytest.raises(ParameterError, match="method"):
        certify(pi_example, "sos")
    with pytest.raises(ParameterError, match="not installed"):
        certify(pi_example, solver="NO_SUCH_SOLVER")
    with pytest.raises(ParameterError, match="refine"):
        certify(pi_example, refine=-1)
    with pytest.raises(ParameterError, match="verify_samples"):
        certify(pi_example, verify_samples=0)


def test_equilibrium_outside_the_partition_is_an_error(pi_example):
    c = pi_example.cells[0]
    away = PiecewiseAffineSystem((Cell(A=c.A, a=c.a, G=[[0, 0, 1, 0, 0]], g=[-1.0]),))  # x3~ >= 1
    with pytest.raises(ParameterError, match="lies in no cell"):
        certify(away)
    moved = PiecewiseAffineSystem((Cell(A=-np.eye(2), a=[1.0, 0.0], G=np.zeros((0, 2)), g=[]),))
    with pytest.raises(ParameterError, match=r"a = 0"):
        certify(moved)


def test_solver_failure_is_numerical_trouble(pi_example, monkeypatch):
    cp = _lmi_problem.cvxpy_module()

    def broken(self, *args, **kwargs):
        raise cp.error.SolverError("simulated failure")

    monkeypatch.setattr(cp.Problem, "solve", broken)
    monkeypatch.setattr(_lmi_problem, "DIRECT_SOLVERS", frozenset())   # Clarabel through CVXPY too
    c = certify(pi_example)
    assert c.status == "numerical trouble" and not c.P and c.verification is None
    names = [a["name"] for a in c.solver["attempts"]]
    assert names == ["CLARABEL", "SCS"]                   # the fallback was tried
    assert all("solver error" in a["status"] for a in c.solver["attempts"])


def test_unconverged_solver_is_not_a_result(pi_example, monkeypatch):
    monkeypatch.setitem(_lmi_problem._SOLVER_OPTIONS, "SCS", {"max_iters": 3})
    c = certify(pi_example, solver="SCS")
    assert c.status == "numerical trouble", c.solver
    assert not c.certified


# --- partitions given by explicit cells ------------------------------------------------

def test_explicit_cells_give_the_same_certificate(pi_example):
    explicit = PiecewiseAffineSystem(tuple(Cell(A=c.A, a=c.a, G=c.G, g=c.g, label=c.label)
                                           for c in pi_example.cells))
    assert explicit.hyperplanes is None
    c = certify(explicit)
    assert c.status == "certified" and c.verification.continuity_error < 1e-9
    assert c.F[0].shape == (7, 6)           # one hyperplane row + the identity


def test_partition_that_is_not_an_arrangement():
    # x1 >= 0 | x1 <= 0, x2 >= 0 | x1 <= 0, x2 <= 0: the plane x2 = 0 cuts the first cell,
    # so it is left out of the continuity matrices (V equal on the two left cells).
    A1 = np.array([[-1.0, 2.0], [-2.0, -1.0]])
    A2 = np.array([[-1.0, 0.5], [-0.5, -2.0]])
    cells = (Cell(A=A1, a=[0, 0], G=[[1, 0]], g=[0]),
             Cell(A=A2, a=[0, 0], G=[[-1, 0], [0, 1]], g=[0, 0]),
             Cell(A=A2, a=[0, 0], G=[[-1, 0], [0, -1]], g=[0, 0]))
    s = PiecewiseAffineSystem(cells)
    struct = lmi_structure(s)
    np.testing.assert_array_equal(struct.kept, [True, False])
    np.testing.assert_array_equal(struct.signs[:, 1], [0, 1, -1])
    c = certify(s)
    assert c.status == "certified"
    np.testing.assert_allclose(c.P[1], c.P[2], atol=1e-12 * np.abs(c.P[1]).max())


def test_samples_reach_a_thin_cell():
    from forcekit.analysis._verify import sample_cells
    A = -np.eye(2)
    thin = Cell(A=A, a=[0, 0], G=[[0, 1], [1, -1e4]], g=[0, 0])      # 0 <= x2 <= x1 / 1e4
    rest = Cell(A=A, a=[0, 0], G=[[0, -1]], g=[0])
    rest2 = Cell(A=A, a=[0, 0], G=[[0, 1], [-1, 1e4]], g=[0, 0])
    s = PiecewiseAffineSystem((thin, rest, rest2))
    pts = sample_cells(s, np.ones(3), 1.0, 50, np.random.default_rng(0))
    assert pts[0].shape[0] == 50 and np.all(thin.contains(pts[0]))
    assert certify(s).status == "certified"
