"""Adjacency, sides and coverage from the sign vectors agree with the LP-based answers.

The cheap paths (:func:`shared_facets`, :func:`side`, the slab coverage of
:func:`uncovered_point`) must give what one LP per question gives
(:func:`shared_facets_lp`, :func:`side_lp`, the polyhedral set difference), on
random partitions: parallel slabs (with and without redundant rows) and
arrangements of crossing lines.  A certificate on a partition by parallel
hyperplanes then makes few LPs, and the fallback solver's time limit is
reported in the certificate's record.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from forcekit.analysis import Cell, PiecewiseAffineSystem, certify, impedance_pwa
from forcekit.analysis import _lmi_matrices, _lmi_problem, _polyhedra, _sliding
from forcekit.models import irb2000_joint1

SETTINGS = settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.too_slow])


def _slabs(direction, offsets, redundant: bool, n: int) -> PiecewiseAffineSystem:
    """Cells between consecutive parallel hyperplanes u.x = t_k (own rows, or every row)."""
    u = np.zeros(n)
    u[: min(n, len(direction))] = direction[:n]
    u = u / np.linalg.norm(u)
    t = np.sort(np.asarray(offsets, float))
    edges = [-np.inf, *t, np.inf]
    cells = []
    for lo, hi in zip(edges[:-1], edges[1:]):
        rows, rhs = [], []
        for tk in t:
            if redundant or tk in (lo, hi):
                s = 1.0 if tk <= lo else -1.0                  # s (u.x - tk) >= 0 on the cell
                rows.append(s * u)
                rhs.append(-s * tk)
        cells.append(Cell(A=-np.eye(n), a=np.zeros(n), G=np.array(rows).reshape(-1, n),
                          g=np.array(rhs)))
    return PiecewiseAffineSystem(cells=tuple(cells))


def _crossing(lines) -> PiecewiseAffineSystem:
    """The nonempty cells of an arrangement of lines in the plane, as explicit cells."""
    H = np.array(lines, float)
    cells = []
    for code in range(2 ** H.shape[0]):
        s = np.array([1.0 if code >> k & 1 else -1.0 for k in range(H.shape[0])])
        G, g = s[:, None] * H[:, :2], s * H[:, 2]
        if _polyhedra.interior_ball(G, g)[0] > 1e-3:             # well inside the tolerance
            cells.append(Cell(A=-np.eye(2), a=np.zeros(2), G=G, g=g))
    return PiecewiseAffineSystem(cells=tuple(cells))


def _same_facets(system):
    H, S = _lmi_matrices.arrangement(system)
    fast = _lmi_matrices.shared_facets(system, H, S)
    slow = _lmi_matrices.shared_facets_lp(system, H, S)
    assert [f[:3] for f in fast] == [f[:3] for f in slow]
    for a, b in zip(fast, slow):
        np.testing.assert_array_equal(a[3], b[3])
        assert a[4] == b[4]
    return fast


direction = st.lists(st.floats(-3, 3).filter(lambda x: abs(x) > 0.1), min_size=1, max_size=3)
offsets = st.lists(st.floats(-50, 50), min_size=1, max_size=6, unique=True).filter(
    lambda t: min(np.diff(np.sort(t)), default=1.0) > 1e-3)


@SETTINGS
@given(direction, offsets, st.booleans(), st.integers(2, 3))
def test_slabs_facets_and_sides_agree_with_lps(direction, offsets, redundant, n):
    system = _slabs(direction, offsets, redundant, n)
    facets = _same_facets(system)
    assert len(facets) == len(system.cells) - 1              # neighbours only
    H, _ = _lmi_matrices.arrangement(system)
    for c in system.cells:
        for h in H:
            assert _polyhedra.side(c.G, c.g, h) == _polyhedra.side_lp(c.G, c.g, h)
    assert _sliding._parallel_cover(system)
    assert system.uncovered_point() is None


@SETTINGS
@given(direction, offsets, st.integers(2, 3))
def test_a_missing_slab_is_found(direction, offsets, n):
    system = _slabs(direction, offsets, False, n)
    if len(system.cells) < 3:
        return
    gap = PiecewiseAffineSystem(cells=system.cells[:1] + system.cells[2:])
    assert not _sliding._parallel_cover(gap)
    x = gap.uncovered_point()
    assert x is not None and gap._indices(x[None, :])[0] < 0


line = st.tuples(st.floats(-1, 1), st.floats(-1, 1), st.floats(-2, 2)).filter(
    lambda r: np.hypot(r[0], r[1]) > 0.2)


@SETTINGS
@given(st.lists(line, min_size=1, max_size=4))
def test_crossing_lines_facets_and_sides_agree_with_lps(lines):
    system = _crossing(lines)
    _same_facets(system)
    H, _ = _lmi_matrices.arrangement(system)
    for c in system.cells:
        for h in H:
            assert _polyhedra.side(c.G, c.g, h) == _polyhedra.side_lp(c.G, c.g, h)


@pytest.fixture(scope="module")
def contact_slabs():
    """The thesis' loop (5.9) on 9 explicit cells cut by parallel planes x3 = const."""
    base = impedance_pwa(irb2000_joint1(), controller="pi", Kc=0.02, Ti=2.0, K=5.0, D=1.0,
                         k=5.0, xc=7.0, xr=10.0)
    system = PiecewiseAffineSystem(cells=base.cells, state_names=base.state_names)
    h = base.hyperplanes[0]
    for j in range(7):
        cut = h.copy()
        cut[-1] = h[-1] + (-1) ** j * (1 + j // 2) * 0.5
        system = system.split(cut)
    return system


def test_parallel_partition_certificate_makes_few_lps(contact_slabs, monkeypatch):
    calls = []
    real = _polyhedra.linprog

    def counting(*args, **kwargs):
        calls.append(1)
        return real(*args, **kwargs)

    monkeypatch.setattr(_polyhedra, "linprog", counting)
    monkeypatch.setattr(_sliding, "linprog", counting)
    _polyhedra.interior_ball.cache_clear()
    _sliding._sliding_lp.cache_clear()
    fresh = PiecewiseAffineSystem(cells=contact_slabs.cells, state_names=contact_slabs.state_names)
    calls.clear()                                           # the partition's own checks done
    cert = certify(fresh)
    assert cert.certified
    # a Chebyshev centre per cell and per shared facet, a few sample boxes: not pairs x planes
    cells = len(fresh.cells)
    assert len(calls) <= 3 * cells, len(calls)


def test_fallback_time_limit_is_reported(monkeypatch):
    system = impedance_pwa(irb2000_joint1(), controller="pi", Kc=0.02, Ti=2.0, K=5.0, D=1.0,
                           k=5.0, xc=7.0, xr=10.0)
    opts = dict(_lmi_problem._SOLVER_OPTIONS["SCS"], time_limit_secs=1e-4)
    monkeypatch.setitem(_lmi_problem._SOLVER_OPTIONS, "SCS", opts)
    cert = certify(system, solver="SCS", refine=0)
    attempt = cert.solver["attempts"][0]
    assert attempt["limits"]["time_limit_secs"] == 1e-4
    assert attempt["stopped"] == "time limit of 0.0001 s reached", attempt
    assert attempt["time"] < 1.0
