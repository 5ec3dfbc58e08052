"""Piecewise polynomial Lyapunov functions of the normalised contact loop, by sum of squares.

For the two cells of ``loop.normalized(k, c)`` (free space and contact, split by
the fixed surface ``h(xi) = 0``) the search looks for polynomials V_o (the cell
holding the rest point) and V_f (the other) of even degree d in the scaled
states ``y = xi / D`` (D a diagonal balancing, ``D_p = 1`` so the surface stays
at distance 1):

* V_o has no constant and no linear terms (V(0) = 0, a minimum there);
* ``V_f = V_o + h q`` with q a free polynomial of degree d - 1: V is continuous
  on the surface as a polynomial identity (V_f - V_o vanishes on the hyperplane
  h = 0 exactly when h divides it);
* in each cell i with its bounding ``g_i(y) >= 0`` (g = +-h, affine), by the
  S-procedure with SOS multipliers (Putinar's form with one constraint):

      V_i - eps |y|^2 - s_i g_i                    is SOS,
      -grad V_i . f_i(y) - eps |y|^2 - r_i g_i     is SOS,    s_i, r_i SOS,

  the second at every corner of the (k, c) box, with its own multipliers r_i.

The Gram bases are the monomials of degree <= d/2 (without the constant in the
cell of the rest point, where every polynomial above vanishes at 0), the
multipliers' of degree <= d/2 - 1.  Each cell's field ``f_i = A_i y + a_i`` is
affine in (k, c) in the normalised coordinates, so the decrease identity is
affine in the field: the convex combination of the corners' identities, with
the combined multipliers and Gram matrices, is the identity at any (k, c) in
the box; the positivity and continuity identities do not involve (k, c).  One
V therefore holds on the whole box.

Near the rest point the identities give ``V >= eps |y|^2`` and
``-dV/dt >= eps |y|^2`` with ``dV/dt = grad V . A_o y + O(|y|^3)``, so the
quadratic part P of V satisfies ``P >= eps I`` and ``A_o^T P + P A_o <= -eps I``
at every corner: a certificate exists only if the rest cell's matrix is
Hurwitz there (the verification checks this Lyapunov inequality too).

The continuous-time field of the loop is continuous across the surface when
the contact has no damping (both cells' fields agree on h = 0); with damping
(c > 0) it jumps, and a continuous V decreasing in both closed cells still
decreases along Filippov solutions only if it also decreases along the sliding
field, which this search does not pose: the polynomial method is limited to
boxes with c = 0.

References
----------
P. A. Parrilo, *Structured semidefinite programs and semialgebraic geometry
methods in robustness and optimization*, PhD thesis, Caltech 2000 (SOS
programs, Gram matrices, the S-procedure/Positivstellensatz multipliers).
A. Papachristodoulou and S. Prajna, "On the construction of Lyapunov functions
using the sum of squares decomposition", Proc. 41st IEEE CDC, 2002
(Lyapunov functions by SOS, with the eps |y|^2 margins).
S. Prajna and A. Papachristodoulou, "Analysis of switched and hybrid systems -
beyond piecewise quadratic methods", Proc. ACC 2003 (piecewise polynomial
Lyapunov functions of piecewise affine systems: continuity through the
boundary polynomial, cell constraints through SOS multipliers).
"""

from __future__ import annotations

import math
import time
import warnings
from dataclasses import dataclass

import numpy as np
from scipy import linalg

from .._core.errors import ParameterError
from ._polynomials import Monomials, exponents
from ._pwa import PiecewiseAffineSystem

__all__ = ["PolynomialLyapunov", "check_degree", "solve_sos", "check_identities", "sampled_decrease",
           "SOS_EPS", "GRAM_TOLERANCE"]

#: Strictness eps of the identities (scaled coordinates, coefficients bounded by COEF_BOUND).
SOS_EPS = 1e-3
#: Bound on the largest coefficient of V_o (fixes the scale of the homogeneous conditions).
COEF_BOUND = 1e3
#: A Gram matrix, once the coefficient residual is absorbed, must have its smallest eigenvalue
#: above this times its norm (about 1e6 times the rounding error of forming it).
GRAM_TOLERANCE = 1e-10
#: Iteration cap of the first-order fallback (SCS): past it, its solutions do not pass the check anyway.
SCS_MAX_ITERS = 2500
#: Degrees offered (even; 2 is a piecewise quadratic function).
DEGREES = (2, 4, 6)


def check_degree(degree) -> int:
    """The degree of V, checked: an even integer in DEGREES."""
    if isinstance(degree, bool) or not isinstance(degree, (int, np.integer)) or int(degree) not in DEGREES:
        raise ParameterError(f"degree = {degree!r}: expected one of {DEGREES} (the even degree of the "
                             "piecewise polynomial Lyapunov function)")
    return int(degree)


@dataclass(frozen=True, eq=False)
class PolynomialLyapunov:
    """A continuous piecewise polynomial V of the normalised coordinates ``xi``.

    ``V(xi) = sum_j coefficients[i][j] prod_l (xi_l / scaling_l) ** exponents[j, l]`` in cell i.

    Attributes
    ----------
    degree : int
    exponents : ndarray (N, n) of int
    scaling : ndarray (n,)
        D of ``y = xi / D``.
    coefficients : tuple of ndarray (N,)
        Per cell of the systems, in their order.
    labels : tuple of str
        The cells' labels.
    surface : ndarray (n + 1,)
        ``h[:n] . y + h[n] = 0``, the surface in the scaled coordinates.
    """

    degree: int
    exponents: np.ndarray
    scaling: np.ndarray
    coefficients: tuple
    labels: tuple
    surface: np.ndarray

    def _monomials(self) -> Monomials:
        return Monomials(self.exponents.shape[1], self.degree)

    def values(self, system: PiecewiseAffineSystem, X: np.ndarray) -> np.ndarray:
        """V at the rows of X (normalised coordinates), each in the first cell holding it."""
        X = np.atleast_2d(np.asarray(X, float))
        Y = X / self.scaling
        mon = self._monomials()
        out = np.full(X.shape[0], np.nan)
        for cell, coef in zip(system.cells, self.coefficients):
            mask = np.isnan(out) & cell.contains(X)
            if mask.any():
                out[mask] = mon.values(coef, Y[mask])
        return out

    def to_dict(self) -> dict:
        return {"degree": self.degree, "exponents": self.exponents.tolist(),
                "scaling": self.scaling.tolist(), "coefficients": [c.tolist() for c in self.coefficients],
                "labels": list(self.labels), "surface": self.surface.tolist()}


def scaling(systems) -> np.ndarray:
    """Balancing D (powers of two) of the cells' matrices over the corners, with D_p = 1 at the surface."""
    M = sum(np.abs(c.A) for s in systems for c in s.cells) + 1e-300
    _, (d, _) = linalg.matrix_balance(M, permute=False, separate=True)
    d = np.exp2(np.round(np.log2(d)))
    H = systems[0].hyperplanes[0]
    p = int(np.argmax(np.abs(H[:-1])))
    return d / d[p]


def _cells(system: PiecewiseAffineSystem, D: np.ndarray):
    """(A, a, G, g0) of each cell in y = xi / D: y' = A y + a, cell G . y + g0 >= 0."""
    out = []
    for c in system.cells:
        if c.G.shape[0] != 1:
            raise ParameterError(f"{system.description or 'the system'}: cell {c.label!r} has "
                                 f"{c.G.shape[0]} bounding rows; the polynomial search takes the two "
                                 "cells of a contact loop (one surface, no extra planes)")
        out.append(((c.A * D[None, :]) / D[:, None], c.a / D, c.G[0] * D, float(c.g[0])))
    return out


def _affine(n: int, G: np.ndarray, g0: float) -> dict:
    poly = {tuple([0] * n): g0} if g0 != 0 else {}
    for i in np.flatnonzero(G):
        e = [0] * n
        e[i] = 1
        poly[tuple(e)] = float(G[i])
    return poly


@dataclass(frozen=True, eq=False)
class _Program:
    """The SOS program's data, kept for the independent check."""

    mon: Monomials
    D: np.ndarray
    origin: int
    cells: tuple          # per corner: per cell (A, a, G, g0)
    gram_bases: tuple     # per identity: (basis of Q, basis of the multiplier)
    identities: tuple     # per identity: (kind, corner or None, cell)


def _bases(n: int, degree: int, homogeneous: bool):
    half = degree // 2
    low = 1 if homogeneous else 0
    return exponents(n, half, low), exponents(n, half - 1, low) if half - 1 >= low else ()


def solve_sos(systems, degree: int, solver: str):
    """Pose and solve the SOS program for the corners' systems (one partition).

    Returns (outcome, data): outcome one of 'feasible', 'infeasible', 'trouble'; data holds
    the solver report and, when feasible, the V coefficients and every Gram matrix.
    """
    import cvxpy as cp

    t0 = time.perf_counter()
    n = systems[0].n
    D = scaling(systems)
    per_corner = [tuple(_cells(s, D)) for s in systems]
    origin = [i for i, c in enumerate(systems[0].cells) if c.contains_origin and c.g[0] > 0]
    if len(systems[0].cells) != 2 or len(origin) != 1:
        raise ParameterError(f"{systems[0].description or 'the system'}: expected two cells with the "
                             "rest point inside one of them")
    o = origin[0]
    other = 1 - o
    mon = Monomials(n, degree)
    N = len(mon)
    G_o, g_o = per_corner[0][o][2], per_corner[0][o][3]
    h = _affine(n, G_o, g_o)
    eps_poly = mon.vector({tuple(2 if j == i else 0 for j in range(n)): 1.0 for i in range(n)})
    cV = cp.Variable(N)
    q_basis = exponents(n, degree - 1)
    q = cp.Variable(len(q_basis))
    cons = [cV[i] == 0 for i, m in enumerate(mon.mons) if sum(m) <= 1]
    cons.append(cp.norm(cV, "inf") <= COEF_BOUND)
    coefs = [None, None]
    coefs[o] = cV
    coefs[other] = cV + mon.product_map(h, q_basis) @ q
    grams, bases, idents = [], [], []
    gmaps: dict = {}

    def identity(poly, cell: int, kind: str, corner):
        homog = cell == o
        zb, sb = _bases(n, degree, homog)
        if homog not in gmaps:
            G_c, g_c = per_corner[0][cell][2], per_corner[0][cell][3]
            mult = (mon.product_map(_affine(n, G_c, g_c), exponents(n, degree - 2)) @
                    Monomials(n, degree - 2).gram_map(sb)) if sb else None
            gmaps[homog] = (mon.gram_map(zb), mult)
        gram, mult = gmaps[homog]
        Q = cp.Variable((len(zb), len(zb)), PSD=True)
        rhs = gram @ cp.vec(Q, order="C")
        S = None
        if mult is not None:
            S = cp.Variable((len(sb), len(sb)), PSD=True)
            rhs = rhs + mult @ cp.vec(S, order="C")
        cons.append(poly == rhs)
        grams.append((Q, S))
        bases.append((zb, sb))
        idents.append((kind, corner, cell))

    for i in (o, other):
        identity(coefs[i] - SOS_EPS * eps_poly, i, "V > 0", None)
    for j, cells in enumerate(per_corner):
        for i in (o, other):
            A, a = cells[i][0], cells[i][1]
            identity(-(mon.lie_map(A, a) @ coefs[i]) - SOS_EPS * eps_poly, i, "dV/dt < 0", j)
    prob = cp.Problem(cp.Minimize(0), cons)
    report = {"name": solver, "status": "", "iterations": None, "objective": None}
    options = {"max_iters": SCS_MAX_ITERS} if solver == "SCS" else {}
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)    # 'inaccurate' is judged by the verification
            prob.solve(solver=solver, **options)
    except cp.error.SolverError as exc:
        report["status"] = f"solver error: {str(exc).splitlines()[0]}"
        return "trouble", dict(report=report, seconds=time.perf_counter() - t0, D=D)
    status = str(prob.status)
    report["status"] = status
    stats = prob.solver_stats
    report["iterations"] = getattr(stats, "num_iters", None)
    out = dict(report=report, seconds=time.perf_counter() - t0, D=D)
    if status in ("infeasible", "infeasible_inaccurate"):
        return "infeasible", out
    if cV.value is None or status not in ("optimal", "optimal_inaccurate"):
        return "trouble", out
    program = _Program(mon=mon, D=D, origin=o, cells=tuple(per_corner), gram_bases=tuple(bases),
                       identities=tuple(idents))
    # V_o without constant and linear terms exactly, V_f = V_o + h q exactly: the definition of V
    vo = np.asarray(cV.value, float).copy()
    vo[[i for i, m in enumerate(mon.mons) if sum(m) <= 1]] = 0.0
    vals = [None, None]
    vals[o] = vo
    vals[other] = vo + mon.product_map(h, q_basis) @ np.asarray(q.value, float)
    V = PolynomialLyapunov(degree=degree, exponents=mon.table.copy(), scaling=D,
                           coefficients=tuple(vals),
                           labels=tuple(c.label for c in systems[0].cells), surface=np.append(G_o, g_o))
    mult_grams = tuple(None if S is None else np.asarray(S.value, float) for _, S in grams)
    out.update(V=V, program=program, Q=tuple(np.asarray(Q.value, float) for Q, _ in grams),
               S=mult_grams)
    return "feasible", out


# --- the independent check -------------------------------------------------------------

def _psd_part(S: np.ndarray) -> np.ndarray:
    w, U = np.linalg.eigh(0.5 * (S + S.T))
    return (U * np.maximum(w, 0.0)) @ U.T


def _absorb(mon: Monomials, basis, Q: np.ndarray, residual: np.ndarray) -> np.ndarray:
    """Q + R with ``z^T R z`` = the residual polynomial (each coefficient on one diagonal or pair)."""
    R = np.zeros_like(Q)
    where: dict = {}
    for i, a in enumerate(basis):
        for j, b in enumerate(basis):
            m = tuple(x + y for x, y in zip(a, b))
            if m not in where or (i == j and where[m][0] != where[m][1]):
                where[m] = (i, j)
    for idx, r in enumerate(residual):
        if r == 0:
            continue
        m = mon.mons[idx]
        if m not in where:
            return None
        i, j = where[m]
        if i == j:
            R[i, i] += r
        else:
            R[i, j] += 0.5 * r
            R[j, i] += 0.5 * r
    return 0.5 * (Q + Q.T) + R


def check_identities(V: PolynomialLyapunov, program: _Program, Q, S) -> dict:
    """Every SOS identity recomputed from V and the Gram matrices, its residual absorbed.

    For each identity ``p = z^T Q z + (sigma) g``: the multiplier's Gram matrix is
    replaced by its positive semidefinite part, p recomputed from V's coefficients
    and the cell data, the coefficient residual ``p - z^T Q z - sigma g`` put into
    Q (``Q + R`` represents p exactly), and the smallest eigenvalue of ``Q + R``
    compared with ``GRAM_TOLERANCE * |Q + R|``.  Passing, p is a sum of squares
    plus a nonnegative multiple of g on the cell (Parrilo 2000, ch. 4; the
    residual argument of H. Peyrl and P. A. Parrilo, ``Computing sum of squares
    decompositions with rational coefficients'', Theor. Comput. Sci. 409, 2008).
    """
    mon = program.mon
    n = mon.n
    eps_poly = mon.vector({tuple(2 if j == i else 0 for j in range(n)): 1.0 for i in range(n)})
    out = {}
    for (kind, corner, cell), (zb, sb), Qm, Sm in zip(program.identities, program.gram_bases, Q, S):
        coef = V.coefficients[cell]
        if kind == "V > 0":
            p = coef - SOS_EPS * eps_poly
            label = f"cell {cell + 1} ({V.labels[cell]}): V - eps|y|^2 - s g is SOS"
        else:
            A, a = program.cells[corner][cell][0], program.cells[corner][cell][1]
            p = -(mon.lie_map(A, a) @ coef) - SOS_EPS * eps_poly
            label = f"corner {corner + 1}, cell {cell + 1} ({V.labels[cell]}): -dV/dt - eps|y|^2 - r g is SOS"
        rhs = mon.gram_map(zb) @ np.asarray(Qm, float).reshape(-1)
        if Sm is not None:
            G_c, g_c = program.cells[0][cell][2], program.cells[0][cell][3]
            sub = Monomials(n, V.degree - 2)
            sigma = sub.gram_map(sb) @ _psd_part(Sm).reshape(-1)
            rhs = rhs + mon.product_map(_affine(n, G_c, g_c), sub.mons) @ sigma
        residual = p - rhs
        Qr = _absorb(mon, zb, np.asarray(Qm, float), residual)
        if Qr is None:
            out[label] = {"eigenvalues": [-math.inf], "threshold": 1e-300, "sense": "> 0", "passed": False,
                          "residual": float(np.max(np.abs(residual)))}
            continue
        ev = np.linalg.eigvalsh(Qr)
        thr = GRAM_TOLERANCE * max(float(np.max(np.abs(ev))), 1e-300)
        out[label] = {"eigenvalues": ev.tolist(), "threshold": thr, "sense": "> 0",
                      "passed": bool(ev[0] > thr), "residual": float(np.max(np.abs(residual)))}
    # the quadratic part of V at the rest point: a Lyapunov matrix of the rest cell at every corner
    o = program.origin
    P = np.zeros((n, n))
    for idx, m in enumerate(mon.mons):
        if sum(m) == 2:
            nz = [i for i in range(n) for _ in range(m[i])]
            i, j = nz
            if i == j:
                P[i, i] = V.coefficients[o][idx]
            else:
                P[i, j] = P[j, i] = 0.5 * V.coefficients[o][idx]
    ev = np.linalg.eigvalsh(P)
    out["quadratic part of V at the rest point: P > 0"] = {
        "eigenvalues": ev.tolist(), "threshold": GRAM_TOLERANCE * float(np.max(np.abs(ev))),
        "sense": "> 0", "passed": bool(ev[0] > GRAM_TOLERANCE * np.max(np.abs(ev)))}
    for j, cells in enumerate(program.cells):
        A = cells[o][0]
        L = A.T @ P + P @ A
        ev = np.linalg.eigvalsh(L)
        thr = GRAM_TOLERANCE * (2 * np.linalg.norm(A, 2) * np.linalg.norm(P, 2))
        out[f"corner {j + 1}: A^T P + P A < 0 (rest cell)"] = {
            "eigenvalues": ev.tolist(), "threshold": float(thr), "sense": "< 0",
            "passed": bool(ev[-1] < -thr)}
    return out


def sample_points(n: int, count: int, rng: np.random.Generator) -> np.ndarray:
    """Scaled states y: random directions at radii log-uniform in [1e-2, 1e2] (the surface lies at
    distance 1 from the rest point in these coordinates, so both cells are well covered)."""
    Y = rng.standard_normal((count, n))
    Y /= np.linalg.norm(Y, axis=1, keepdims=True)
    Y *= np.exp(rng.uniform(math.log(1e-2), math.log(1e2), (count, 1)))
    return Y


def sampled_decrease(V: PolynomialLyapunov, system: PiecewiseAffineSystem, Y: np.ndarray):
    """(min V/|y|^2, max dV/dt/|y|^2, continuity error) at scaled states Y, dV/dt from the
    gradient (exponent table) and the system's own cells (not the program's maps)."""
    mon = V._monomials()
    X = Y * V.scaling
    vmin, dmax = math.inf, -math.inf
    r2 = np.sum(Y ** 2, axis=1)
    assigned = np.zeros(Y.shape[0], bool)
    for cell, coef in zip(system.cells, V.coefficients):
        mask = cell.contains(X) & ~assigned
        assigned |= mask
        if not mask.any():
            continue
        Ym, Xm = Y[mask], X[mask]
        F = (Xm @ cell.A.T + cell.a) / V.scaling
        dV = np.sum(mon.gradients(coef, Ym) * F, axis=1)
        vmin = min(vmin, float(np.min(mon.values(coef, Ym) / r2[mask])))
        dmax = max(dmax, float(np.max(dV / r2[mask])))
    # continuity on the surface: both cells' polynomials at points of h(y) = 0
    H = V.surface
    p = int(np.argmax(np.abs(H[:-1])))
    Ys = Y.copy()
    Ys[:, p] = -(Ys @ H[:-1] - Ys[:, p] * H[p] + H[-1]) / H[p]
    v0, v1 = (mon.values(c, Ys) for c in V.coefficients)
    cont = float(np.max(np.abs(v0 - v1) / np.maximum(np.maximum(np.abs(v0), np.abs(v1)), 1e-300)))
    return vmin, dmax, cont


def trajectory_decrease(V: PolynomialLyapunov, system: PiecewiseAffineSystem, starts: np.ndarray,
                        t_end: float = 3.0, step: float = 5e-4, every: int = 4) -> tuple[float, int]:
    """Largest relative change of V between samples (every ``every`` steps) along simulated
    trajectories, and the number of surface crossings they made.

    Each step is the exact flow of the affine field of the cell holding the state at its start
    (``expm`` of the augmented matrix): the field is continuous across the surface (no contact
    damping), so a step that crosses it errs by O(step^2) only.
    """
    n = system.n
    steps = []
    for cell in system.cells:
        M = np.zeros((n + 1, n + 1))
        M[:n, :n], M[:n, n] = cell.A * step, cell.a * step
        E = linalg.expm(M)
        steps.append((E[:n, :n], E[:n, n]))
    H = V.surface
    G0, g0 = system.cells[0].G[0], float(system.cells[0].g[0])   # two cells: the first, or the other
    worst, crossings = -math.inf, 0
    count = int(round(t_end / step))
    for x0 in np.atleast_2d(starts):
        x = np.asarray(x0, float).copy()
        X = [x.copy()]
        for j in range(count):
            Phi, gam = steps[0] if float(G0 @ x) + g0 >= 0 else steps[1]
            x = Phi @ x + gam
            if (j + 1) % every == 0:
                X.append(x.copy())
        X = np.array(X)
        vals = V.values(system, X)
        rise = np.diff(vals) / np.maximum(np.abs(vals[:-1]), 1e-300)
        worst = max(worst, float(np.max(rise)) if rise.size else -math.inf)
        side = np.sign((X / V.scaling) @ H[:-1] + H[-1])
        crossings += int(np.sum(side[1:] != side[:-1]))
    return worst, crossings
