"""Piecewise quadratic Lyapunov functions: the examples of Johansson & Rantzer (1998).

M. Johansson and A. Rantzer, "Computation of piecewise quadratic Lyapunov
functions for hybrid systems", IEEE Trans. Automatic Control 43(4):555-559,
1998 (also M. Johansson, *Piecewise linear control systems*, PhD thesis, Lund
1999, ch. 4):

* the introductory example: two Hurwitz matrices switched on the line x1 = 0,
  with no common quadratic Lyapunov function but a piecewise quadratic one;
* Example 1: four cells bounded by the diagonals x2 = +-x1, two elliptic spirals
  alternating; stable with a piecewise quadratic function, no global quadratic
  one.

What the tests assert about each example is proved in the test itself (the
claims of the paper are facts about these matrices), so the LMIs are checked
against mathematics, not against another solver.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from forcekit.analysis import PiecewiseAffineSystem, certify, max_decay_rate
from forcekit.analysis._lmi_matrices import lmi_structure
from forcekit.analysis._verify import verify

# --- the introductory example: x1 <= 0 -> A1, x1 >= 0 -> A2 -----------------------------

A1_INTRO = np.array([[-5.0, -4.0], [-1.0, -2.0]])
A2_INTRO = np.array([[-2.0, -4.0], [20.0, -2.0]])


@pytest.fixture(scope="module")
def intro():
    return PiecewiseAffineSystem.from_hyperplanes([[1, 0, 0]], {(-1,): A1_INTRO, (1,): A2_INTRO})


def test_intro_example_has_no_common_quadratic_lyapunov_function(intro):
    # Both matrices are Hurwitz and the field is continuous (same second column).
    assert np.linalg.eigvals(A1_INTRO).real.max() < 0
    assert np.linalg.eigvals(A2_INTRO).real.max() < 0
    np.testing.assert_array_equal(A1_INTRO[:, 1], A2_INTRO[:, 1])
    # Proof that no V = x^T P x works.  The cells are half-planes and dV/dt = x^T M x is
    # even in x, so V must decrease along A1 and A2 on the whole plane: P would be a
    # common Lyapunov matrix, hence also one of A2^-1 (congruence by A2^-1) and of every
    # conic combination A1 + mu A2^-1, which would then be Hurwitz.  But A1 A2 has a
    # negative real eigenvalue -mu, so A1 + mu A2^-1 is singular (Shorten & Narendra's
    # condition for pairs of second-order systems).
    lam = np.linalg.eigvals(A1_INTRO @ A2_INTRO)
    negative = [-l.real for l in lam if abs(l.imag) < 1e-12 and l.real < 0]
    assert negative
    for mu in negative:
        M = A1_INTRO + mu * np.linalg.inv(A2_INTRO)
        assert abs(np.linalg.det(M)) < 1e-9 * np.linalg.norm(M) ** 2
    q = certify(intro, "quadratic")
    assert q.status == "not certified" and not q.P
    assert q.solver["status"] in ("infeasible", "infeasible_inaccurate")


def test_intro_example_has_a_verified_piecewise_quadratic_function(intro):
    p = certify(intro, "piecewise")
    assert p.status == "certified" and p.refinements == 0 and p.verification.passed
    P1, P2 = p.P
    # continuity on x1 = 0: the x2^2 coefficients agree
    assert P1[1, 1] == pytest.approx(P2[1, 1], rel=1e-9)
    # V decreases along a trajectory that switches cells
    sol = solve_ivp(lambda t, x: intro.flow(x), (0, 3), [1.0, 0.0], rtol=1e-10, atol=1e-12,
                    dense_output=True)
    X = sol.sol(np.linspace(0, 3, 600)).T
    assert np.any(X[:, 0] > 0) and np.any(X[:, 0] < 0)
    assert np.all(np.diff(p.value(X)) < 0)


def test_intro_example_decay_rate_is_bracketed_below_its_proven_bound(intro):
    # A1 has the eigenvector (-1, 1) for -1: that ray lies in the cell x1 <= 0 and is
    # invariant, so trajectories on it decay like exp(-t) and no V between multiples of
    # |x|^2 can decay faster than exp(-2 t): alpha <= 2.
    np.testing.assert_allclose(A1_INTRO @ [-1.0, 1.0], -np.array([-1.0, 1.0]))
    r = max_decay_rate(intro)
    assert r.certified and r.certificate.verification.decay_rate == r.alpha
    assert 1.9 <= r.alpha <= 2.0
    assert certify(intro, decay_rate=2.05).status != "certified"


# --- Example 1: four cones, two elliptic spirals ---------------------------------------

A1_EX1 = np.array([[-0.1, 1.0], [-5.0, -0.1]])      # cells with |x1| >= |x2|
A2_EX1 = np.array([[-0.1, 5.0], [-1.0, -0.1]])      # cells with |x2| >= |x1|


def _example1(A_side, A_top):
    # hyperplanes -x1 + x2 and -x1 - x2: both >= 0 on the left cone x1 <= -|x2|
    return PiecewiseAffineSystem.from_hyperplanes(
        [[-1, 1, 0], [-1, -1, 0]],
        {(1, 1): A_side, (-1, -1): A_side, (1, -1): A_top, (-1, 1): A_top})


@pytest.fixture(scope="module")
def example1():
    return _example1(A1_EX1, A2_EX1)


def test_example1_cells_are_the_four_cones(example1):
    assert len(example1.cells) == 4
    for x, A in (((-2, 1), A1_EX1), ((2, -1), A1_EX1), ((1, 2), A2_EX1), ((-1, -2), A2_EX1)):
        np.testing.assert_allclose(example1.flow(np.array(x, float)), A @ np.array(x, float))


def test_example1_has_no_global_quadratic_lyapunov_function(example1):
    # Proof: x = (1, 1) lies in the closure of the upper cone (field A2), y = (-1, 1) in
    # that of the left cone (field A1), and for every symmetric P
    #     x^T (A2^T P + P A2) x + y^T (A1^T P + P A1) y = 7.6 tr P,
    # positive for P > 0: V = x^T P x grows near x or near y.
    x, y = np.array([1.0, 1.0]), np.array([-1.0, 1.0])
    rng = np.random.default_rng(3)
    for _ in range(20):
        M = rng.normal(size=(2, 2))
        P = M + M.T
        lhs = x @ (A2_EX1.T @ P + P @ A2_EX1) @ x + y @ (A1_EX1.T @ P + P @ A1_EX1) @ y
        assert lhs == pytest.approx(7.6 * np.trace(P), rel=1e-12, abs=1e-12)
    q = certify(example1, "quadratic")
    assert q.status == "not certified" and not q.P
    assert q.solver["status"] in ("infeasible", "infeasible_inaccurate")


def test_example1_analytic_piecewise_function_and_its_decay_rate(example1):
    # V = 5 x1^2 + x2^2 on the side cones, x1^2 + 5 x2^2 on the others: each is the
    # invariant of its spiral up to the damping, A^T P + P A = -0.2 P exactly, and the
    # two agree on x2 = +-x1 (6 x1^2).  So dV/dt = -0.2 V along every trajectory.
    Ps, Pt = np.diag([5.0, 1.0]), np.diag([1.0, 5.0])
    np.testing.assert_allclose(A1_EX1.T @ Ps + Ps @ A1_EX1, -0.2 * Ps, atol=1e-14)
    np.testing.assert_allclose(A2_EX1.T @ Pt + Pt @ A2_EX1, -0.2 * Pt, atol=1e-14)
    E = lmi_structure(example1).E
    order = [Ps if np.allclose(c.A, A1_EX1) else Pt for c in example1.cells]
    Z = [np.zeros((2, 2))] * 4
    d = np.ones(3)
    assert verify(example1, order, Z, Z, E, d).passed
    assert verify(example1, order, Z, Z, E, d, decay_rate=0.19).passed
    v = verify(example1, order, Z, Z, E, d, decay_rate=0.21)
    assert not v.passed and v.sampled_dV_max > 0


def test_example1_piecewise_certificate_and_decay_rate(example1):
    p = certify(example1, "piecewise")
    assert p.status == "certified" and p.refinements == 0 and p.verification.passed
    # By the analytic function above, V_a(x(t)) = exp(-0.2 t) V_a(x(0)) exactly, so no V
    # between multiples of |x|^2 decays faster than exp(-0.2 t): alpha <= 0.2, and the
    # LMIs get within 1 % of it.
    r = max_decay_rate(example1, rtol=1e-2)
    assert 0.198 <= r.alpha <= 0.2 and r.alpha_failed <= 0.2 + 1e-12
    assert certify(example1, decay_rate=0.205).status != "certified"


def test_example1_with_negative_damping_is_never_certified():
    # A_i + 0.2 I: the same analytic V now satisfies dV/dt = +0.2 V along every
    # trajectory, so |x| grows without bound and no Lyapunov function exists.
    s = _example1(A1_EX1 + 0.2 * np.eye(2), A2_EX1 + 0.2 * np.eye(2))
    sol = solve_ivp(lambda t, x: s.flow(x), (0, 20), [1.0, 0.0], rtol=1e-10, atol=1e-12)
    assert np.linalg.norm(sol.y[:, -1]) > np.exp(0.1 * 20) / np.sqrt(5)
    for method in ("quadratic", "piecewise"):
        assert certify(s, method).status != "certified"
