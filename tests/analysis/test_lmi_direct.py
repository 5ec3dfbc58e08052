"""Clarabel called on forcekit's own conic data gives what the CVXPY formulation gives, bit for bit."""

from __future__ import annotations

import numpy as np
import pytest

from forcekit.analysis import Cell, PiecewiseAffineSystem, impedance_contact_loop, impedance_pwa
from forcekit.analysis import _lmi_problem as lmi
from forcekit.analysis._lmi_matrices import arrangement, lmi_structure, state_scaling
from forcekit.models import irb2000_joint1

CASE = dict(controller="pi", Kc=0.02, Ti=2.0, xc=7.0, xr=10.0)


@pytest.fixture(scope="module")
def model():
    return irb2000_joint1()


def _problem(system, method, decay_rate=0.0, corners=()):
    st = lmi_structure(system)
    H, _ = arrangement(system)
    d = state_scaling(system, H, tuple(corners))
    return lmi.build_problem(st, method, d, decay_rate,
                             corners=tuple(lmi_structure(c).Abar for c in corners))


def _three_cells(model):
    """The thesis loop with its free cell cut once more (x3 = c - 0.5): three explicit cells."""
    base = impedance_pwa(model, K=5.0, D=1.0, k=5.0, **CASE)
    h = base.hyperplanes[0].copy()
    h[-1] += 0.5
    return PiecewiseAffineSystem(cells=base.cells, state_names=base.state_names).split(h)


def _cvxpy_data(problem):
    cp = lmi.cvxpy_module()
    z = cp.Variable(problem.nz)
    cons = [cp.reshape(C @ z + c, (N, N), order="F") >> 0 for _, N, C, c in problem.lmis]
    if problem.nonneg.stop > problem.nonneg.start:
        cons.append(z[problem.nonneg] >= 0)
    data, _, _ = cp.Problem(cp.Minimize(z[problem.nz - 1]), cons).get_problem_data(solver="CLARABEL")
    return data


@pytest.fixture(scope="module")
def problems(model):
    """(name, problem): two methods, a decay rate, three cells, robust corners, an infeasible loop."""
    thesis = impedance_pwa(model, K=5.0, D=1.0, k=5.0, **CASE)
    bad = impedance_pwa(model, controller="pi", Kc=2.0, Ti=0.01, K=50.0, D=0.01, k=50.0, xc=7.0, xr=10.0)
    loop = impedance_contact_loop(model, K=5.0, D=1.0, **{k: v for k, v in CASE.items()})
    corners = [loop.normalized(k) for k in (1.0, 10.0)]
    return [("piecewise", _problem(thesis, "piecewise")), ("quadratic", _problem(thesis, "quadratic")),
            ("decay", _problem(thesis, "piecewise", decay_rate=0.2)),
            ("three cells", _problem(_three_cells(model), "piecewise")),
            ("corners", _problem(corners[0], "piecewise", corners=corners[1:])),
            ("infeasible", _problem(bad, "piecewise"))]


def test_the_conic_data_are_cvxpys_entry_for_entry(problems):
    for name, problem in problems:
        A, b, q, nonneg, psd = lmi.clarabel_data(problem)
        ref = _cvxpy_data(problem)
        Ar = ref["A"]
        assert A.shape == Ar.shape, name
        assert np.array_equal(A.indptr, Ar.indptr) and np.array_equal(A.indices, Ar.indices), name
        assert np.array_equal(A.data, Ar.data), name              # same bits: no tolerance
        assert np.array_equal(b, ref["b"]) and np.array_equal(q, ref["c"]), name
        assert nonneg == ref["dims"].nonneg and psd == tuple(ref["dims"].psd), name


def test_a_direct_solve_equals_the_cvxpy_solve_bit_for_bit(problems):
    outcomes = set()
    for name, problem in problems:
        direct = lmi.solve(problem, "CLARABEL")
        through = lmi._solve_cvxpy(problem, "CLARABEL", {})
        assert direct.outcome == through.outcome, name
        outcomes.add(direct.outcome)
        same = {k: v for k, v in direct.report.items() if k != "time"}
        assert same == {k: v for k, v in through.report.items() if k != "time"}, name
        if through.z is None:
            assert direct.z is None, name
        else:
            assert np.array_equal(direct.z, through.z), name
    assert outcomes == {"feasible", "infeasible"}                # both kinds were exercised


def test_new_data_in_the_same_structure_and_other_structures(model):
    """Two gain points share every shape and index, yet each solve sees its own numbers."""
    a = _problem(impedance_pwa(model, K=5.0, D=1.0, k=5.0, **CASE), "piecewise")
    b = _problem(impedance_pwa(model, K=12.0, D=2.5, k=5.0, **CASE), "piecewise")
    three = _problem(_three_cells(model), "piecewise")
    Aa, Ab, A3 = (lmi.clarabel_data(p)[0] for p in (a, b, three))
    assert Aa.shape == Ab.shape and not np.array_equal(Aa.toarray(), Ab.toarray())
    assert A3.shape != Aa.shape
    for p in (a, b, a):                  # solved again after another point: same bits as fresh
        direct, through = lmi.solve(p, "CLARABEL"), lmi._solve_cvxpy(p, "CLARABEL", {})
        assert np.array_equal(direct.z, through.z)
    # the cached svec indices are per block size: a 5 x 5 and a 6 x 6 block do not share them
    five, six = lmi._svec_rows(5), lmi._svec_rows(6)
    assert five[0].size == 15 and six[0].size == 21
    assert lmi._svec_rows(5) is five
    with pytest.raises(ValueError):
        five[0][0] = 1                                           # read-only: no caller can spoil it


def test_svec_rows_are_the_upper_triangle_column_by_column():
    a, b, diag = lmi._svec_rows(3)
    pairs = [(i, j) for j in range(3) for i in range(j + 1)]
    assert a.tolist() == [i + 3 * j for i, j in pairs]
    assert b.tolist() == [j + 3 * i for i, j in pairs]
    assert diag.tolist() == [i == j for i, j in pairs]


def test_other_solvers_still_go_through_cvxpy(problems, monkeypatch):
    calls = []
    monkeypatch.setattr(lmi, "_solve_cvxpy", lambda p, s, o: calls.append(s) or "cvxpy")
    assert lmi.solve(problems[0][1], "SCS") == "cvxpy" and calls == ["SCS"]
    monkeypatch.setattr(lmi, "_clarabel_module", lambda: None)        # Clarabel not importable
    assert lmi.solve(problems[0][1], "CLARABEL") == "cvxpy" and calls == ["SCS", "CLARABEL"]


def test_a_failed_direct_solve_is_trouble_worded_as_cvxpy_words_it(problems, monkeypatch):
    clarabel = lmi._clarabel_module()

    class Failing:
        def __init__(self, *args):
            pass

        def solve(self):
            return type("Solution", (), {"status": "NumericalError", "x": [], "iterations": 3,
                                         "solve_time": 0.0})()

    monkeypatch.setattr(clarabel, "DefaultSolver", Failing)
    res = lmi.solve(problems[0][1], "CLARABEL")
    assert res.outcome == "trouble" and res.z is None
    assert res.report["status"].startswith("solver error: Solver 'CLARABEL' failed")


def test_direct_solvers_can_be_routed_through_cvxpy(problems, monkeypatch):
    calls = []
    monkeypatch.setattr(lmi, "DIRECT_SOLVERS", frozenset())
    monkeypatch.setattr(lmi, "_solve_cvxpy", lambda p, s, o: calls.append(s) or "cvxpy")
    assert lmi.solve(problems[0][1], "CLARABEL") == "cvxpy" and calls == ["CLARABEL"]
