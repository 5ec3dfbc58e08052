"""Facets where Filippov sliding motion is possible, and whether the cells cover R^n.

On a facet between cell i (the side where ``h . x + h0 >= 0``) and cell j, with
``phi_i(x) = h . (A_i x + a_i)`` and ``phi_j(x) = h . (A_j x + a_j)``, a
Filippov solution can stay on the facet for a positive time only where the two
normal components have opposite signs: **attractive** sliding where
``phi_i < 0 < phi_j`` (both fields point at the facet), **repulsive** sliding
where ``phi_i > 0 > phi_j`` (a non-unique solution may also slide there).  The
velocity is then the convex combination tangent to the facet,

    f_0 = (phi_j f_i - phi_i f_j) / (phi_j - phi_i),

which neither cell's decrease condition controls when V is only continuous:
the one-sided gradients differ across the facet, and ``grad V . f_0`` may be
positive while ``grad V_i . f_i`` and ``grad V_j . f_j`` are negative (the
sliding motion can diverge with both cell matrices Hurwitz).  If V is
continuously differentiable across the facet, ``grad V . f_0`` is the convex
combination of the two cells' decrease rates and sliding is covered.  Where
``phi_i`` and ``phi_j`` agree as functions on the facet (the normal component
of the field is continuous, as at the thesis' contact surface), the only
tangent velocities occur where both vanish and are covered by continuity alone.
Motion confined to an intersection of facets (codimension 2 or more, where three
or more cells meet) is not analysed separately.

Detection is one LP per facet and kind: the largest ``s`` with
``phi_i(x) <= -s w_i``, ``phi_j(x) >= s w_j`` on the facet (``w`` the norm of
the affine function), capped; sliding is possible iff ``s > 0`` (up to the
partition's tolerance), and the LP's optimum is a witness point.

Coverage of R^n is decided exactly by polyhedral set difference: R^n minus the
cells one after the other, keeping only full-dimensional pieces (an uncovered
set is open, so it holds a ball); a remaining piece's Chebyshev centre lies in
no cell.

References
----------
A. F. Filippov, *Differential Equations with Discontinuous Righthand Sides*,
Kluwer 1988 (solutions on discontinuity surfaces, the sliding vector field);
D. Shevitz and B. Paden, "Lyapunov stability theory of nonsmooth systems",
IEEE Trans. Automatic Control 39(9):1910-1914, 1994 (a C^1 V decreasing along
every field of the Filippov set); M. Johansson, *Piecewise Linear Control
Systems*, Springer LNCIS 284, 2003 (piecewise quadratic functions and sliding
modes); M. Baotic, "Polytopic computations in constrained optimal control",
Automatika 50, 2009 (the set difference of polyhedra as a union of pieces).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import linprog

from . import _polyhedra as poly
from ._pwa import PiecewiseAffineSystem

__all__ = ["SlidingFacet", "sliding_facets", "uncovered_point", "hyperplane_text"]


@dataclass(frozen=True)
class SlidingFacet:
    """A facet of the partition on which sliding motion is possible.

    Attributes
    ----------
    plus, minus : int
        The cells on the side ``h . x + h0 >= 0`` and on the other side.
    hyperplane : ndarray (n+1,)
        ``[h, h0]``, normalised (``|h| = 1``), pointing into ``plus``.
    kinds : tuple of str
        ``"attractive"`` and/or ``"repulsive"``.
    witness : ndarray (n,)
        A point of the facet where sliding of the first kind occurs.
    """

    plus: int
    minus: int
    hyperplane: np.ndarray
    kinds: tuple[str, ...]
    witness: np.ndarray

    def describe(self, system: PiecewiseAffineSystem) -> str:
        """E.g. ``'cells 0 (+) | 1 (-) on x2 = 0 (attractive, e.g. at x = [1, 0])'``."""
        def lab(i):
            c = system.cells[i].label
            return f"{i} ({c})" if c else str(i)
        names = system.state_names or tuple(f"x{k + 1}" for k in range(system.n))
        w = ", ".join(f"{v + 0.0:.4g}" for v in self.witness)      # + 0.0: no "-0"
        return (f"cells {lab(self.plus)} | {lab(self.minus)} on "
                f"{hyperplane_text(self.hyperplane, names)} "
                f"({' and '.join(self.kinds)}, e.g. at x = [{w}])")


def hyperplane_text(hbar: np.ndarray, names) -> str:
    """``h . x + h0 = 0`` written out, e.g. ``'x2 = 0'`` or ``'x1 - 0.5 x3 + 1 = 0'``."""
    n = len(names)
    terms = []
    for k in range(n):
        c = float(hbar[k])
        if abs(c) < 1e-12:
            continue
        mag = "" if abs(abs(c) - 1) < 1e-12 else f"{abs(c):.4g} "
        sign = "-" if c < 0 else "+"
        terms.append((sign, f"{mag}{names[k]}"))
    text = ("-" if terms[0][0] == "-" else "") + terms[0][1]
    for sign, t in terms[1:]:
        text += f" {sign} {t}"
    h0 = float(hbar[n])
    if abs(h0) > 1e-12:
        text += f" {'-' if h0 < 0 else '+'} {abs(h0):.4g}"
    return text + " = 0"


def _normal_component(cell, h: np.ndarray) -> tuple[np.ndarray, float]:
    """``phi(x) = c . x + c0 = h . (A x + a)``."""
    return cell.A.T @ h, float(h @ cell.a)


@poly.memoised_lp
def _sliding_lp(G, g, hbar, phi_plus, phi_minus, sign: float):
    """Largest s with ``sign phi_plus <= -s w``, ``sign phi_minus >= s w`` on the facet."""
    n = G.shape[1]
    Gn, gn = poly.normalise(G, g) if G.shape[0] else (G, g)
    offsets = [abs(phi_plus[1]), abs(phi_minus[1])]
    frame = poly._frame(np.append(gn, hbar[n]))
    rows, rhs = [], []
    for k in range(Gn.shape[0]):
        rows.append(np.append(-Gn[k], 0.0))               # G x + g >= 0
        rhs.append(gn[k])
    for (c, c0), side, off in ((phi_plus, 1.0, offsets[0]), (phi_minus, -1.0, offsets[1])):
        w = float(np.linalg.norm(c)) + off / frame
        if w == 0.0:
            return -np.inf, None, frame                     # phi == 0: never strictly signed
        # side * sign * (c x + c0) + s w <= 0
        rows.append(np.append(side * sign * c, w))
        rhs.append(-side * sign * c0)
    obj = np.zeros(n + 1)
    obj[-1] = -1.0
    res = linprog(obj, A_ub=np.array(rows), b_ub=np.array(rhs),
                  A_eq=np.append(hbar[:n], 0.0)[None, :], b_eq=[-hbar[n]],
                  bounds=[(None, None)] * n + [(None, frame)], method="highs")
    if res.status != 0:
        return -np.inf, None, frame
    return float(res.x[-1]), res.x[:n], frame


def sliding_facets(system: PiecewiseAffineSystem, H: np.ndarray, S: np.ndarray) -> list[SlidingFacet]:
    """Every shared facet on which attractive or repulsive sliding is possible.

    ``H``, ``S``: the normalised hyperplanes and the cells' sides
    (:func:`~._lmi_matrices.arrangement`).
    """
    from ._lmi_matrices import shared_facets

    out = []
    for i, j, k, _, _ in shared_facets(system, H, S):
        plus, minus = (i, j) if S[i, k] > 0 else (j, i)
        hbar = np.array(H[k], dtype=float)
        cp, cm = system.cells[plus], system.cells[minus]
        G = np.vstack([cp.G, cm.G])
        g = np.concatenate([cp.g, cm.g])
        fp, fm = _normal_component(cp, hbar[:-1]), _normal_component(cm, hbar[:-1])
        kinds, witness = [], None
        if np.array_equal(fp[0], fm[0]) and fp[1] == fm[1]:
            continue            # one normal component on both sides: never of opposite signs
        for kind, sign in (("attractive", 1.0), ("repulsive", -1.0)):
            s, x, frame = _sliding_lp(G, g, hbar, fp, fm, sign)
            if s > poly.RADIUS_TOL * frame and x is not None:
                kinds.append(kind)
                witness = x if witness is None else witness
        if kinds:
            hbar.setflags(write=False)
            witness.setflags(write=False)
            out.append(SlidingFacet(plus=plus, minus=minus, hyperplane=hbar, kinds=tuple(kinds),
                                    witness=witness))
    return out


def _unit_rows(G: np.ndarray, g: np.ndarray) -> np.ndarray:
    if not G.shape[0]:
        return np.zeros((0, G.shape[1] + 1))
    return np.column_stack(poly.normalise(G, g))


def _has_row(rows: np.ndarray, wanted: np.ndarray) -> bool:
    """Some row of ``rows`` equals some row of ``wanted`` (both normalised)."""
    if not rows.shape[0] or not wanted.shape[0]:
        return False
    d = np.abs(rows[:, None, :] - wanted[None, :, :]).max(axis=2)
    return bool(np.any(d <= 1e-12))


def _parallel_cover(system: PiecewiseAffineSystem) -> bool:
    """True if every row of every cell is normal to one direction u and the cells cover R^n.

    Such cells are slabs ``lo <= u . x <= hi``: they cover R^n iff their
    intervals cover the line (endpoints touching count), decided by sorting.
    False means "not decided here" (other partitions, or a gap: the set
    difference then finds the witness).
    """
    rows = [_unit_rows(c.G, c.g) for c in system.cells]
    if any(not r.shape[0] for r in rows):
        return True                                             # a cell is the whole space
    n = system.n
    u = rows[0][0, :n]
    spans = []
    for r in rows:
        lo, hi = -np.inf, np.inf
        for row in r:
            if np.array_equal(row[:n], u):
                lo = max(lo, -row[n])                           # u.x + g >= 0
            elif np.array_equal(row[:n], -u):
                hi = min(hi, row[n])                            # -u.x + g >= 0
            else:
                return False
        spans.append((lo, hi))
    spans.sort()
    reach = -np.inf
    for lo, hi in spans:
        if lo > reach:
            return False
        reach = max(reach, hi)
    return reach == np.inf


def uncovered_point(system: PiecewiseAffineSystem) -> np.ndarray | None:
    """A point of R^n that lies in no cell, or None if the cells cover R^n.

    Exact up to the partition's tolerance (pieces holding no ball of radius
    ``RADIUS_TOL`` in the unit frame are dropped): R^n minus each cell in
    turn, ``P minus C = union_k (P, row_1..row_{k-1} of C >= 0, row_k of C <= 0)``.
    """
    if _parallel_cover(system):
        return None
    n = system.n
    pieces = [(np.zeros((0, n)), np.zeros(0))]
    for c in system.cells:
        if not c.G.shape[0]:
            return None                                         # a cell is the whole space
        rows = _unit_rows(c.G, c.g)
        nxt = []
        for G, g in pieces:
            # shared hyperplanes (the usual case) are decided without an LP
            own = _unit_rows(G, g)
            if _has_row(own, -rows):
                nxt.append((G, g))                              # opposite sides of a plane
                continue
            both = poly.interior_ball(np.vstack([G, c.G]), np.concatenate([g, c.g]))[0]
            if both <= poly.RADIUS_TOL:
                nxt.append((G, g))                              # the cell misses the piece
                continue
            for k in range(c.G.shape[0]):
                if _has_row(own, rows[k:k + 1]):
                    continue                                    # the piece is inside row k
                Gk = np.vstack([G, c.G[:k], -c.G[k:k + 1]])
                gk = np.concatenate([g, c.g[:k], -c.g[k:k + 1]])
                if poly.interior_ball(Gk, gk)[0] > poly.RADIUS_TOL:
                    nxt.append((Gk, gk))
        pieces = nxt
        if not pieces:
            return None
    best, witness = poly.RADIUS_TOL, None
    for G, g in pieces:                                         # the roundest piece's centre
        r, centre, _ = poly.interior_ball(G, g)
        if r > best and centre is not None and system._indices(centre[None, :])[0] < 0:
            best, witness = r, centre
    return witness
