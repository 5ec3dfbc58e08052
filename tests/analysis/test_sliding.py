"""Sliding motion and coverage: no certificate for a partition that does not warrant one.

Two classes of false certificates the cell-wise conditions of Johansson and
Rantzer (1998) alone would give:

* a switching surface on which Filippov sliding motion is possible and diverges,
  with both cell matrices Hurwitz (V continuous but not C^1 across the surface
  decreases in each cell and still grows along the sliding motion);
* a partition that leaves part of the state space without dynamics.

The ground truth of every case is proved in the test: the sliding rate in closed
form (the sliding solution ``x1(t) = x1(0) exp(sigma t)`` on ``x2 = 0`` is a
Filippov solution), and a point of the missing cell that no other cell holds.
"""

from __future__ import annotations

import dataclasses
import re

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from forcekit import ParameterError
from forcekit.analysis import Cell, PiecewiseAffineSystem, certify
from forcekit.analysis import _polyhedra as poly
from forcekit.analysis._lmi_matrices import lmi_structure, state_scaling
from forcekit.analysis._lmi_problem import build_problem, decode, solve
from forcekit.analysis._sliding import sliding_facets, uncovered_point
from forcekit.analysis._verify import verify

# The issue's example: one hyperplane x2 = 0, both matrices Hurwitz.
A_UP = np.array([[1.0, 3.0], [-1.0, -2.0]])      # x2 >= 0
A_DOWN = np.array([[1.0, -3.0], [1.0, -2.0]])    # x2 <= 0


def _two_cells(A_up, A_down, rotation=None):
    """Cells x2 >= 0 (A_up) and x2 <= 0 (A_down), optionally in coordinates y = R x."""
    R = np.eye(2) if rotation is None else rotation
    h = R @ np.array([0.0, 1.0])                      # x2 = e2 . x = (R e2) . y
    return PiecewiseAffineSystem.from_hyperplanes(
        [[h[0], h[1], 0.0]], {(1,): R @ A_up @ R.T, (-1,): R @ A_down @ R.T})


def _sliding_rate(A_up, A_down) -> tuple[float, float, float]:
    """(phi_up, phi_down, sigma) per unit x1 on x = (x1, 0), x1 > 0 (closed form).

    ``phi = e2 . A e1`` is the normal component of each field; the Filippov
    sliding field is ``(phi_down f_up - phi_up f_down) / (phi_down - phi_up)``,
    whose x1-component is ``sigma x1``.
    """
    pu, pd = A_up[1, 0], A_down[1, 0]
    sigma = (pd * A_up[0, 0] - pu * A_down[0, 0]) / (pd - pu)
    return pu, pd, sigma


def _hurwitz(A) -> bool:
    return bool(np.linalg.eigvals(A).real.max() < 0)


def test_issue_example_has_a_divergent_sliding_mode_and_is_not_certified():
    # proof: both matrices Hurwitz (trace -1, det 1); on x2 = 0, x1 > 0 the upper field
    # points down (phi = -x1) and the lower one up (phi = +x1): attractive sliding, with
    # the sliding field (x1, 0): x1(t) = x1(0) e^t.
    assert _hurwitz(A_UP) and _hurwitz(A_DOWN)
    pu, pd, sigma = _sliding_rate(A_UP, A_DOWN)
    assert pu < 0 < pd and sigma == 1.0
    s = _two_cells(A_UP, A_DOWN)
    facets = sliding_facets(s, *_arrangement(s))
    assert len(facets) == 1 and set(facets[0].kinds) == {"attractive", "repulsive"}
    f = facets[0]
    assert (f.plus, f.minus) == (0, 1) and abs(f.witness[1]) < 1e-12
    for method in ("piecewise", "quadratic"):
        c = certify(s, method)
        assert c.status == "not certified" and not c.certified, (method, c.reason)
        assert "sliding is possible on" in c.reason and "x2 = 0" in c.reason
        assert "infeasible after 2 refinements" in c.reason
    assert "C^1" in certify(s, "piecewise").reason


def _arrangement(s):
    from forcekit.analysis._lmi_matrices import arrangement
    return arrangement(s)


def test_the_old_continuous_function_is_rejected_by_the_verifier():
    # The cell-wise LMIs without the C^1 condition are feasible for the issue's example
    # (that was the false certificate); the verifier, which knows nothing of the solver,
    # rejects those matrices: grad V jumps across x2 = 0 and V grows along the sliding field.
    s = _two_cells(A_UP, A_DOWN)
    struct = lmi_structure(s)
    assert struct.sliding
    d = state_scaling(s, struct.hyperplanes)
    old = build_problem(dataclasses.replace(struct, sliding=()), "piecewise", d)
    res = solve(old, "CLARABEL")
    assert res.outcome == "feasible"
    m = decode(old, res.z)
    v = verify(s, m["P"], m["U"], m["W"], struct.E, d)
    assert not v.passed
    assert v.gradient_jump > 1e-3 and v.sampled_dV_max > 0
    assert any("sliding motion" in n for n in v.notes)
    # the LMI eigenvalue checks of the cells alone pass: only the sliding checks fail
    assert all(rec["passed"] for rec in v.lmi_eigenvalues.values())


def test_convergent_sliding_is_certified_with_a_c1_function():
    # On x2 = 0 the fields (-x1, -x1) and (-x1, x1) give the sliding field (-x1, 0): the
    # sliding motion converges, and V = |x|^2 proves it (A + A^T = -2 I in both cells).
    up = np.array([[-1.0, 1.0], [-1.0, -1.0]])
    down = np.array([[-1.0, -1.0], [1.0, -1.0]])
    pu, pd, sigma = _sliding_rate(up, down)
    assert pu < 0 < pd and sigma == -1.0
    s = _two_cells(up, down)
    c = certify(s, "piecewise")
    assert c.status == "certified" and c.verification.passed
    assert c.sliding and "x2 = 0" in c.sliding[0]
    assert c.verification.gradient_jump < 1e-9
    assert c.verification.sliding_facets == c.sliding
    d = c.to_dict()
    assert d["reason"].startswith("a piecewise quadratic Lyapunov function was found")
    assert d["sliding"] == list(c.sliding)


# --- property test: random systems with a divergent sliding mode ------------------------

@st.composite
def divergent_sliding(draw):
    """Two Hurwitz matrices switched on x2 = 0 with attractive, divergent sliding on x1 > 0,
    in coordinates rotated by a random angle."""
    f = st.floats
    pu = draw(f(-5.0, -0.2))                # (A_up)_21 < 0: the upper field points down
    pd = draw(f(0.2, 5.0))                  # (A_down)_21 > 0
    sigma = draw(f(0.05, 3.0))              # the sliding rate
    lam = pd / (pd - pu)
    u = draw(f(-3.0, 3.0))
    a11 = (u, (sigma - lam * u) / (1.0 - lam))
    mats = []
    for a, a21 in zip(a11, (pu, pd)):
        tau, delta = draw(f(0.2, 3.0)), draw(f(0.2, 3.0))
        a22 = -a - tau                                   # trace -tau < 0
        a12 = (a * a22 - delta) / a21                    # det = delta > 0
        mats.append(np.array([[a, a12], [a21, a22]]))
    theta = draw(f(0.0, 2 * np.pi))
    R = np.array([[np.cos(theta), -np.sin(theta)], [np.sin(theta), np.cos(theta)]])
    return mats[0], mats[1], R


def _assert_divergent_sliding_is_never_certified(A_up, A_down, R, refine, methods):
    # ground truth, proved from the matrices: both Hurwitz, sliding attractive on x1 > 0
    # with rate sigma > 0 (in the unrotated coordinates)
    assert _hurwitz(A_up) and _hurwitz(A_down)
    pu, pd, sigma = _sliding_rate(A_up, A_down)
    assert pu < 0 < pd and sigma > 0
    s = _two_cells(A_up, A_down, R)
    for method in methods:
        c = certify(s, method, refine=refine, verify_samples=400)
        assert c.status != "certified", (method, A_up, A_down, c.reason)


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(divergent_sliding())
def test_divergent_sliding_is_never_certified(case):
    # a global quadratic V is C^1, so sliding is covered for it by the cell conditions;
    # the slow sweep below also runs that method
    _assert_divergent_sliding_is_never_certified(*case, refine=0, methods=("piecewise",))


@pytest.mark.slow
@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(divergent_sliding())
def test_divergent_sliding_is_never_certified_with_refinement(case):
    _assert_divergent_sliding_is_never_certified(*case, refine=2,
                                                 methods=("piecewise", "quadratic"))


# --- coverage ----------------------------------------------------------------------------

def _saturation(drop=None):
    """x' = A x + B sat(K x): the cells K x >= 1, |K x| <= 1, K x <= -1 (Johansson 1999, ch. 4)."""
    A = np.array([[0.0, 1.0], [-1.0, -1.0]])
    B = np.array([0.0, 1.0])
    K = np.array([-0.5, -0.5])
    cells = [Cell(A=A, a=B, G=[K], g=[-1.0], label="upper"),
             Cell(A=A + np.outer(B, K), a=[0, 0], G=[K, -K], g=[1.0, 1.0], label="linear"),
             Cell(A=A, a=-B, G=[-K], g=[-1.0], label="lower")]
    return PiecewiseAffineSystem(tuple(c for i, c in enumerate(cells) if i != drop))


def _witness(message: str) -> np.ndarray:
    found = re.search(r"no cell holds x = \[([^\]]*)\]", message)
    assert found, message
    return np.array([float(v) for v in found.group(1).split(",")])


def test_saturation_system_is_certified_and_refused_without_a_cell():
    assert certify(_saturation()).status == "certified"
    assert uncovered_point(_saturation()) is None and _saturation().uncovered_point() is None
    for drop in (0, 2):
        s = _saturation(drop)
        with pytest.raises(ParameterError, match="do not cover") as e:
            certify(s)
        x = _witness(str(e.value))
        assert s._indices(x[None, :])[0] == -1                      # in no remaining cell
        assert _saturation().cells[drop].contains(x)[0]             # in the removed one


@st.composite
def partition_with_a_hole(draw):
    """An arrangement of 2-3 random lines in the plane (one through the origin), x' = -x on
    every cell, with one nonempty cell that does not hold the origin removed."""
    p = draw(st.integers(2, 3))
    f = st.floats(-1.0, 1.0)
    H = []
    for k in range(p):
        angle = draw(st.floats(0.0, np.pi))
        h0 = 0.0 if k == 0 else draw(f)
        H.append([np.cos(angle), np.sin(angle), h0])
    H = np.array(H)
    cells = []
    for signs in np.array(np.meshgrid(*[[1, -1]] * p)).T.reshape(-1, p):
        G, g = signs[:, None] * H[:, :2], signs * H[:, 2]
        if poly.interior_ball(G, g)[0] > poly.RADIUS_TOL:
            cells.append(Cell(A=-np.eye(2), a=[0, 0], G=G, g=g, label=str(signs)))
    away = [i for i, c in enumerate(cells)
            if not c.contains_origin and poly.interior_ball(c.G, c.g)[0] > 1e-3]
    drop = draw(st.sampled_from(away)) if away else None
    explicit = draw(st.booleans())
    return H, cells, drop, explicit


@settings(max_examples=200, deadline=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])
@given(partition_with_a_hole())
def test_a_partition_with_a_hole_is_never_certified(case):
    H, cells, drop, explicit = case
    if drop is None:
        return          # every cell holds the origin: nothing to remove without moving it
    removed = cells[drop]
    kept = tuple(c for i, c in enumerate(cells) if i != drop)
    s = PiecewiseAffineSystem(kept, hyperplanes=None if explicit else H)
    # ground truth: the removed cell's Chebyshev centre lies in no kept cell
    r, centre, _ = poly.interior_ball(removed.G, removed.g)
    assert r > 1e-3 and s._indices(centre[None, :])[0] == -1
    with pytest.raises(ParameterError, match="do not cover") as e:
        certify(s, refine=0)
    x = _witness(str(e.value))
    assert s._indices(x[None, :])[0] == -1
