"""Cell boundings, continuity matrices and state scaling for the Lyapunov LMIs.

For a piecewise affine system with cells ``X_i = {x : G_i x + g_i >= 0}`` and
augmented state ``x_bar = [x; 1]``:

* **cell bounding** (Johansson 1999, Def. 4.2 / thesis Def. A.1): a matrix
  ``E_bar_i`` with ``E_bar_i x_bar >= 0`` on ``X_i``.  For a cell that does not
  contain the origin (``i in I1``) it is ``[[G_i, g_i], [0, 1]]`` (rows
  normalised); the last row ``1 >= 0`` lets the S-procedure use the affine
  products ``(G_k x + g_k) * 1``.  A cell containing the origin (``i in I0``)
  has the homogeneous bounding ``E_i`` made of the rows through the origin only
  (none if the origin is interior).
* **continuity matrix** (Johansson 1999, Def. 4.1 / thesis Def. A.2): with the
  partition's hyperplanes ``H_bar = [h_k, h0_k]`` (normalised) and the side
  ``s_ik`` of cell i, ``F_bar_i = [diag(s_i) H_bar; I_{n+1}]``.  On a boundary
  between cells i and j the rows of the hyperplanes separating them vanish and
  all other rows agree, so ``F_bar_i x_bar = F_bar_j x_bar`` there and every
  ``P_bar_i = F_bar_i^T T F_bar_i`` is continuous across the partition
  (the construction of Johansson 1999).  A hyperplane that cuts through some cell (a
  partition that is not an arrangement) is left out of every F: continuity
  still holds, at the price of a smaller search space.
* **state scaling**: a diagonal ``S = diag(d_1..d_n, d_{n+1})`` (powers of two)
  balancing ``sum_i |A_i|`` and making the affine hyperplanes of the scaled
  system lie at distance ~1; LMIs are congruence-invariant, so the scaled
  problem is equivalent and better conditioned.

References
----------
M. Johansson, *Piecewise linear control systems*, PhD thesis, Lund 1999,
Definitions 4.1-4.2 and Theorem 4.1; M. Johansson and A. Rantzer,
IEEE TAC 43(4), 1998; Henriksson 2000, Appendix A.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import linalg

from . import _polyhedra as poly
from ._pwa import PiecewiseAffineSystem

__all__ = ["LMIStructure", "lmi_structure", "cell_bounding", "arrangement", "state_scaling",
           "shared_facets", "shared_facets_lp"]

_SAME_RTOL = 1e-10


@dataclass(frozen=True, eq=False)
class LMIStructure:
    """Everything the LMIs of one partition need, in the original coordinates.

    Attributes
    ----------
    origin : tuple of bool
        ``i in I0`` (the cell contains the origin).
    Abar : tuple of ndarray
        ``A_i`` (n x n) for I0 cells, ``[[A_i, a_i], [0, 0]]`` for I1 cells.
    E : tuple of ndarray
        Cell boundings: (m, n) for I0, (m+1, n+1) for I1 (rows normalised).
    F : tuple of ndarray
        Continuity matrices F_bar_i ((p'+n+1) x (n+1)) over the kept hyperplanes.
    hyperplanes : ndarray (p, n+1)
        Normalised hyperplanes of the partition.
    signs : ndarray (cells, p)
        Side of each cell (0: the hyperplane cuts the cell).
    kept : ndarray of bool (p,)
        Hyperplanes used in F (those that cut no cell).
    sliding : tuple of SlidingFacet
        Shared facets on which Filippov sliding is possible
        (:func:`~._sliding.sliding_facets`): the piecewise LMIs make V
        continuously differentiable across them.
    """

    origin: tuple[bool, ...]
    Abar: tuple[np.ndarray, ...]
    E: tuple[np.ndarray, ...]
    F: tuple[np.ndarray, ...]
    hyperplanes: np.ndarray
    signs: np.ndarray
    kept: np.ndarray
    sliding: tuple = ()


def cell_bounding(system: PiecewiseAffineSystem, i: int) -> np.ndarray:
    """E_i (homogeneous rows, I0 cells) or E_bar_i = [[G g], [0 1]] (I1 cells), rows normalised."""
    c = system.cells[i]
    n = system.n
    if c.G.shape[0]:
        Gn, gn = poly.normalise(c.G, c.g)
    else:
        Gn, gn = np.zeros((0, n)), np.zeros(0)
    if c.contains_origin:
        return Gn[c.homogeneous_rows].copy()
    E = np.zeros((Gn.shape[0] + 1, n + 1))
    E[:-1, :n], E[:-1, n], E[-1, n] = Gn, gn, 1.0
    return E


def _canonical(row: np.ndarray, n: int) -> np.ndarray:
    r = row / np.linalg.norm(row[:n])
    k = int(np.flatnonzero(np.abs(r[:n]) > 1e-12)[0])
    return -r if r[k] < 0 else r


def arrangement(system: PiecewiseAffineSystem) -> tuple[np.ndarray, np.ndarray]:
    """Normalised hyperplanes (p, n+1) of the partition and the sides (cells, p) of its cells.

    A system built from hyperplanes uses them directly; otherwise the distinct
    bounding rows of all cells are collected and each cell's side is read from
    its rows or, for a hyperplane that does not bound it, found by LP.
    """
    n = system.n
    if system.hyperplanes is not None:
        H = system.hyperplanes / np.linalg.norm(system.hyperplanes[:, :n], axis=1)[:, None]
        return H, np.array(system.signs, dtype=int)
    if "_arrangement" not in system.__dict__:
        # kept on the (immutable) system: the structure, the verification and the refinement ask
        system.__dict__["_arrangement"] = _explicit_arrangement(system)
    H, S = system.__dict__["_arrangement"]
    return H.copy(), S.copy()


def _explicit_arrangement(system: PiecewiseAffineSystem) -> tuple[np.ndarray, np.ndarray]:
    n = system.n
    planes: list[np.ndarray] = []
    for c in system.cells:
        for k in range(c.G.shape[0]):
            r = _canonical(np.append(c.G[k], c.g[k]), n)
            if planes:
                # allclose(r, q, rtol=0, atol=tol_q) for every plane q at once
                P = np.array(planes)
                tol = _SAME_RTOL * (1 + np.abs(P[:, n]))
                if np.any(np.all(np.abs(r[None, :] - P) <= tol[:, None], axis=1)):
                    continue
            planes.append(r)
    H = np.array(planes).reshape(len(planes), n + 1)
    tol = _SAME_RTOL * (1 + np.abs(H[:, n]))
    S = np.zeros((len(system.cells), len(planes)), dtype=int)
    for i, c in enumerate(system.cells):
        if c.G.shape[0]:
            R = np.column_stack([c.G, c.g]) / np.linalg.norm(c.G, axis=1)[:, None]
            same = np.any(np.all(np.abs(R[:, None, :] - H[None]) <= tol[None, :, None], axis=2), axis=0)
            flipped = np.any(np.all(np.abs(R[:, None, :] + H[None]) <= tol[None, :, None], axis=2), axis=0)
        else:
            same = flipped = np.zeros(len(planes), dtype=bool)
        for k, q in enumerate(planes):
            if same[k]:
                S[i, k] = 1
            elif flipped[k]:
                S[i, k] = -1
            else:
                S[i, k] = poly.side(c.G, c.g, q)
    return H, S


def state_scaling(system: PiecewiseAffineSystem, H: np.ndarray,
                  others: tuple[PiecewiseAffineSystem, ...] = ()) -> np.ndarray:
    """Diagonal scaling d (n+1,) of ``x_bar = diag(d) z_bar``, powers of two.

    States: LAPACK balancing (``gebal`` via :func:`scipy.linalg.matrix_balance`)
    of ``sum_i |A_i|`` (over the cells of ``system`` and of the ``others`` on
    the same partition, the corners of a robust problem).  Augmented coordinate: the geometric mean of
    ``|h_k D| / |h0_k|`` over the hyperplanes not through the origin, so that
    in scaled coordinates they lie at distance ~1 (1 if there are none).
    """
    n = system.n
    M = sum(np.abs(c.A) for s in (system, *others) for c in s.cells)
    M = M + 1e-300  # keep gebal away from exactly zero rows/columns
    _, (d, _) = linalg.matrix_balance(M, permute=False, separate=True)
    d = np.exp2(np.round(np.log2(d)))
    affine = np.abs(H[:, n]) > 1e-12 if H.size else np.zeros(0, dtype=bool)
    dn = 1.0
    if np.any(affine):
        ratios = np.linalg.norm(H[affine, :n] * d[None, :], axis=1) / np.abs(H[affine, n])
        dn = float(np.exp2(np.round(np.mean(np.log2(ratios)))))
    return np.append(d, dn)


#: Two normalised normals count as parallel for the cheap adjacency test beyond this |cos|;
#: nearer pairs are left to the LP (its tolerances decide there).
_PARALLEL_COS = 1.0 - 1e-6
#: Parallel hyperplanes closer than this (unit frame) are left to the LP.
_SEPARATION_TOL = 1e-6


def _cheaply_apart(H: np.ndarray, opposite: np.ndarray) -> bool:
    """True if cells on opposite sides of every hyperplane in ``opposite`` share no facet.

    Two cells on opposite sides of two hyperplanes k, k' meet at most in
    ``h_k = 0 and h_k' = 0``: of dimension n - 2 if the planes cross, empty if
    they are parallel and apart.  Nearly parallel or nearly coincident pairs
    are inconclusive (the LP decides them).
    """
    if opposite.size < 2:
        return False
    n = H.shape[1] - 1
    Ho = H[opposite]
    cos = Ho[:, :n] @ Ho[:, :n].T
    frame = max(1.0, float(np.max(np.abs(Ho[:, n]))))
    a, b = np.triu_indices(opposite.size, 1)
    for p, q in zip(a, b):
        c = cos[p, q]
        if abs(c) < _PARALLEL_COS:
            return True                                   # crossing planes: codimension 2
        same = Ho[p] - np.sign(c) * Ho[q]
        if np.max(np.abs(same[:n])) == 0.0 and abs(same[n]) > _SEPARATION_TOL * frame:
            return True                                   # parallel and apart: empty
    return False


def _facet_lp(system: PiecewiseAffineSystem, H: np.ndarray, i: int, j: int, k: int):
    ci, cj = system.cells[i], system.cells[j]
    G = np.vstack([ci.G, cj.G])
    g = np.concatenate([ci.g, cj.g])
    return poly.interior_ball(G, g, on=H[k])


def shared_facets_lp(system: PiecewiseAffineSystem, H: np.ndarray, S: np.ndarray
                     ) -> list[tuple[int, int, int, np.ndarray, float]]:
    """:func:`shared_facets` with one LP per pair of cells and separating hyperplane.

    The reference the cheap test of :func:`shared_facets` is checked against.
    """
    out = []
    m = len(system.cells)
    for i in range(m):
        for j in range(i + 1, m):
            opposite = np.flatnonzero(S[i] * S[j] < 0)
            if system.hyperplanes is not None and opposite.size != 1:
                continue
            for k in opposite:
                r, c, s = _facet_lp(system, H, i, j, int(k))
                if r > poly.RADIUS_TOL and c is not None:
                    out.append((i, j, int(k), c, r * s))
    return out


def shared_facets(system: PiecewiseAffineSystem, H: np.ndarray, S: np.ndarray
                  ) -> list[tuple[int, int, int, np.ndarray, float]]:
    """(i, j, k, centre, radius) for cells i < j sharing an (n-1)-dimensional facet in hyperplane k.

    ``centre`` is a point in the facet's relative interior and ``radius`` the
    radius (original units) of a ball around it inside the facet (capped).

    Adjacency is read from the sign vectors first: cells on opposite sides of
    two crossing (or two parallel, distinct) hyperplanes share no facet, so
    only pairs separated by one hyperplane (and the inconclusive ones) get the
    facet's Chebyshev-centre LP, which also gives the centre.  The answer is
    kept per partition (the structure, the verification and the sliding
    analysis all ask for it).
    """
    key = (H.tobytes(), H.shape, S.tobytes(), S.shape)
    cache = system.__dict__.setdefault("_shared_facets", {})
    if key not in cache:
        out = []
        m = len(system.cells)
        for i in range(m):
            for j in range(i + 1, m):
                opposite = np.flatnonzero(S[i] * S[j] < 0)
                if opposite.size == 0 or (system.hyperplanes is not None and opposite.size != 1):
                    continue
                if _cheaply_apart(H, opposite):
                    continue
                for k in opposite:
                    r, c, s = _facet_lp(system, H, i, j, int(k))
                    if r > poly.RADIUS_TOL and c is not None:
                        out.append((i, j, int(k), c, r * s))
        cache[key] = out
    return [(i, j, k, c.copy(), r) for i, j, k, c, r in cache[key]]


def lmi_structure(system: PiecewiseAffineSystem) -> LMIStructure:
    """Cell boundings, continuity matrices and the augmented dynamics of every cell."""
    n = system.n
    H, S = arrangement(system)
    kept = np.all(S != 0, axis=0) if S.size else np.zeros(0, dtype=bool)
    Hk = H[kept]
    origin, Abar, E, F = [], [], [], []
    for i, c in enumerate(system.cells):
        o = c.contains_origin
        origin.append(o)
        if o:
            Abar.append(c.A.copy())
        else:
            Ab = np.zeros((n + 1, n + 1))
            Ab[:n, :n], Ab[:n, n] = c.A, c.a
            Abar.append(Ab)
        E.append(cell_bounding(system, i))
        F.append(np.vstack([S[i, kept][:, None] * Hk, np.eye(n + 1)]))
    from ._sliding import sliding_facets

    return LMIStructure(origin=tuple(origin), Abar=tuple(Abar), E=tuple(E), F=tuple(F),
                        hyperplanes=H, signs=S, kept=kept,
                        sliding=tuple(sliding_facets(system, H, S)))
