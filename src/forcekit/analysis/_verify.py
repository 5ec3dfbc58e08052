"""A-posteriori verification of a Lyapunov certificate, independent of the solver.

From the returned matrices alone (P_i, U_i, W_i, E_i) and the system, with
NumPy only:

1. **LMIs**: every matrix of Theorem A.1 is recomputed,
   ``P_i - E_i^T W_i^+ E_i`` and ``A_i^T P_i + P_i A_i + E_i^T U_i^+ E_i`` with
   ``U^+ = max(U, 0)`` (so the S-procedure multipliers used really are
   nonnegative), congruence-scaled by the diagonal state scaling (exact: powers
   of two) and its eigenvalues computed; it passes if they clear zero by
   ``tolerance`` times the norm of the terms that form it.
2. **Cell boundings**: ``E_i x_bar >= 0`` on points sampled in cell i (the
   S-procedure is only valid if it holds).
3. **Continuity**: ``V_i = V_j`` on points sampled in every shared facet; on
   every facet where Filippov sliding is possible (:mod:`._sliding`) also
   ``grad V_i = grad V_j`` (checked on the whole hyperplane from the matrices),
   and ``dV/dt < 0`` along the sliding vector field at points sampled where
   sliding occurs.
4. **Sampling**: ``V > 0`` and ``dV/dt < 0`` (``dV/dt + alpha V < 0`` with a
   decay rate alpha) on points sampled in every cell
   (rejection sampling in a box scaled to the system, at radii from 1e-2 to
   1e2 times the distance of the switching surfaces; hit-and-run from the
   cell's Chebyshev centre for cells the box barely meets; the origin excluded).

References
----------
Johansson 1999, Theorem 4.1 (what is verified); Henriksson 2000, Appendix A.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
from scipy import linalg

from . import _polyhedra as poly
from ._lmi_matrices import arrangement, shared_facets
from ._pwa import PiecewiseAffineSystem
from ._sliding import sliding_facets

__all__ = ["Verification", "verify", "DEFAULT_TOLERANCE"]

#: Relative margin an LMI's eigenvalues must clear (times the norm of its terms): about
#: 1e6 times the rounding error of forming the matrix, far below the margins the unit
#: normalisation gives (typically 1e-7 to 1e-4).
DEFAULT_TOLERANCE = 1e-10
#: Largest relative mismatch |V_i - V_j| / max(|V_i|, |V_j|) on shared facets.
CONTINUITY_TOLERANCE = 1e-6
#: Largest relative jump of grad V across a sliding facet (the LMIs make it zero by
#: construction, so only rounding remains).
GRADIENT_TOLERANCE = 1e-9


@dataclass(frozen=True, eq=False)
class Verification:
    """Outcome of the independent check of a certificate.

    Attributes
    ----------
    passed : bool
        All checks below passed.
    lmi_eigenvalues : dict
        Per LMI (e.g. ``"cell 1 (contact): dV/dt < 0"``): ``{"eigenvalues":
        [...], "threshold": float, "sense": "> 0" or "< 0", "passed": bool}``;
        eigenvalues of the congruence-scaled matrix, ``threshold`` the margin
        they must clear (``tolerance`` times the norm of the LMI's terms).
    continuity_error : float
        Largest relative mismatch of V across shared facets (0 if none).
    sampled_V_min : float
        Smallest ``V(x) / |z_bar|^2`` over the samples (z_bar: scaled x_bar).
    sampled_dV_max : float
        Largest ``(dV/dt + alpha V) / |z_bar|^2`` over the samples (alpha the
        decay rate, 0 by default).
    samples : int
        Number of sampled points (cells and facets).
    tolerance : float
        Relative LMI tolerance used.
    decay_rate : float
        The rate alpha verified: ``dV/dt <= -alpha V`` (0: plain decrease).
    gradient_jump : float
        Largest relative jump of grad V across the facets where sliding is
        possible (0 if there are none).
    sliding_facets : tuple of str
        Those facets, described (:meth:`~._sliding.SlidingFacet.describe`).
    notes : tuple of str
        What failed or was noteworthy.
    seconds : float
        Time the verification took.
    """

    passed: bool
    lmi_eigenvalues: dict
    continuity_error: float
    sampled_V_min: float
    sampled_dV_max: float
    samples: int
    tolerance: float
    notes: tuple[str, ...] = ()
    seconds: float = 0.0
    decay_rate: float = 0.0
    gradient_jump: float = 0.0
    sliding_facets: tuple[str, ...] = ()

    def to_dict(self) -> dict:
        """JSON-friendly mapping."""
        return {"passed": self.passed, "lmi_eigenvalues": self.lmi_eigenvalues,
                "continuity_error": self.continuity_error, "sampled_V_min": self.sampled_V_min,
                "sampled_dV_max": self.sampled_dV_max, "samples": self.samples,
                "tolerance": self.tolerance, "decay_rate": self.decay_rate,
                "gradient_jump": self.gradient_jump, "sliding_facets": list(self.sliding_facets),
                "notes": list(self.notes), "seconds": self.seconds}


def _augment(X: np.ndarray) -> np.ndarray:
    return np.hstack([X, np.ones((X.shape[0], 1))])


def values(P: np.ndarray, A: np.ndarray, a: np.ndarray, X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """V and dV/dt of one cell's quadratic form at the rows of X (N, n)."""
    n = X.shape[1]
    Xb = X if P.shape[0] == n else _augment(X)
    dX = X @ A.T + a
    dXb = dX if P.shape[0] == n else np.hstack([dX, np.zeros((X.shape[0], 1))])
    PX = Xb @ P
    return np.einsum("ij,ij->i", PX, Xb), 2.0 * np.einsum("ij,ij->i", PX, dXb)


def sample_box(system: PiecewiseAffineSystem, d: np.ndarray, H: np.ndarray) -> float:
    """Half-width R (scaled coordinates) of the sampling box: twice the farthest affine surface."""
    n = system.n
    if not H.size:
        return 1.0
    dist = np.abs(H[:, n]) / np.linalg.norm(H[:, :n] * d[None, :n], axis=1)
    return max(1.0, 2.0 * float(dist.max()))


def _hit_and_run(G: np.ndarray, g: np.ndarray, x0: np.ndarray, count: int, steps: int,
                 rng: np.random.Generator) -> np.ndarray:
    """``count`` parallel hit-and-run chains in the bounded polytope {G x + g >= 0} from x0."""
    X = np.repeat(x0[None, :], count, axis=0)
    for _ in range(steps):
        Dr = rng.standard_normal(X.shape)
        Dr /= np.linalg.norm(Dr, axis=1, keepdims=True)
        slack = X @ G.T + g                          # >= 0
        rate = Dr @ G.T                              # slack + t rate >= 0
        with np.errstate(divide="ignore", invalid="ignore"):
            tmax = np.where(rate < 0, -slack / rate, np.inf).min(axis=1)
            tmin = np.where(rate > 0, -slack / rate, -np.inf).max(axis=1)
        tmax, tmin = np.maximum(tmax, 0.0), np.minimum(tmin, 0.0)
        X = X + (tmin + (tmax - tmin) * rng.random(count))[:, None] * Dr
    return X


def sample_cells(system: PiecewiseAffineSystem, d: np.ndarray, R: float, per_cell: int,
                 rng: np.random.Generator) -> list[np.ndarray]:
    """About ``per_cell`` points (original coordinates) in every cell, none at the origin."""
    n = system.n
    dn = d[:n]
    m = len(system.cells)
    U = rng.uniform(-1.0, 1.0, (6 * per_cell * m, n))
    rho = 10.0 ** rng.uniform(-2.0, 2.0, (U.shape[0], 1))
    Z = R * rho * U
    Z = Z[np.linalg.norm(Z, axis=1) > 1e-9 * R]
    X = Z * dn[None, :]
    idx = system._indices(X)
    out = []
    for i, c in enumerate(system.cells):
        Xi = X[idx == i][:per_cell]
        if Xi.shape[0] < per_cell:
            # the box barely meets the cell: hit-and-run inside cell ∩ box, scaled coordinates
            need = per_cell - Xi.shape[0]
            Gs = c.G * dn[None, :]
            for box in (R, 10 * R, 1e3 * R):
                Gb = np.vstack([Gs, np.eye(n), -np.eye(n)])
                gb = np.concatenate([c.g, np.full(2 * n, box)])
                r, z0, _ = poly.interior_ball(Gb, gb)
                if r > poly.RADIUS_TOL and z0 is not None:
                    Zh = _hit_and_run(Gb, gb, z0, need, 25, rng)
                    Xi = np.vstack([Xi, Zh * dn[None, :]])
                    break
        out.append(Xi)
    return out


def _clipped(M, m: int, name: str, notes: list) -> np.ndarray:
    """max(M, 0), symmetrised: the S-procedure needs nonnegative multipliers.

    Negative entries (interior-point round-off, ~1e-9) are set to 0 before the
    LMIs are checked, so the check is of the matrices actually valid; clipping
    of more than 1e-6 of the largest entry is noted.
    """
    if M is None or np.size(M) == 0:
        return np.zeros((m, m))
    M = np.asarray(M, dtype=float)
    M = 0.5 * (M + M.T)
    low = float(np.min(M))
    if low < -1e-6 * max(float(np.max(np.abs(M))), np.finfo(float).tiny):
        notes.append(f"{name} had negative entries down to {low:.3g}, clipped to 0")
    return np.maximum(M, 0.0)


def _lmi_check(name: str, M: np.ndarray, scale: float, sense: str, tol: float, out: dict) -> bool:
    ev = linalg.eigvalsh(0.5 * (M + M.T))
    thr = tol * max(scale, np.finfo(float).tiny)
    ok = bool(ev[0] > thr) if sense == "> 0" else bool(ev[-1] < -thr)
    out[name] = {"eigenvalues": [float(e) for e in ev], "threshold": float(thr), "sense": sense,
                 "passed": ok}
    return ok


def verify(system: PiecewiseAffineSystem, P, U, W, E, d: np.ndarray, *, samples: int = 2000,
           seed: int = 0, tolerance: float = DEFAULT_TOLERANCE,
           decay_rate: float = 0.0) -> Verification:
    """Check a certificate without the solver (see the module docstring).

    Parameters
    ----------
    system : PiecewiseAffineSystem
    P : sequence of ndarray
        Per cell: n x n (V = x^T P x) or (n+1) x (n+1) (V = x_bar^T P x_bar).
    U, W : sequence of ndarray or None
        S-procedure multipliers for E (W None: positivity is checked on P's
        homogeneous block alone, as for one global quadratic function).
    E : sequence of ndarray
        Cell boundings (rows over x for n x n P, over x_bar otherwise).
    d : ndarray (n+1,)
        Diagonal scaling used for the eigenvalue checks (congruence).
    samples : int
        Total number of sample points over the cells (at least 20 per cell).
    tolerance : float
        Relative margin the LMIs' eigenvalues must clear.
    decay_rate : float
        alpha >= 0: check ``dV/dt < -alpha V`` instead of ``dV/dt < 0``.
    """
    t0 = time.perf_counter()
    n = system.n
    notes: list[str] = []
    lmis: dict = {}
    ok = True
    rng = np.random.default_rng(seed)
    alpha = float(decay_rate)
    decrease = "dV/dt < 0" if alpha == 0 else f"dV/dt < -{alpha:g} V"
    for i, c in enumerate(system.cells):
        lab = f"cell {i}" + (f" ({c.label})" if c.label else "")
        Pi = np.asarray(P[i], float)
        N = Pi.shape[0]
        s = d[:n] if N == n else d
        Ss = np.outer(s, s)
        if N == n and not c.contains_origin:
            notes.append(f"{lab}: homogeneous P on a cell without the origin")
        if N == n:
            Ab = c.A
        else:
            Ab = np.zeros((N, N))
            Ab[:n, :n], Ab[:n, n] = c.A, c.a
        if N == n and np.any(c.a != 0):
            ok = False
            notes.append(f"{lab}: a != 0 with a homogeneous V: the origin is not an equilibrium")
        Ei = np.asarray(E[i], float).reshape(-1, N)
        Ui = _clipped(U[i], Ei.shape[0], f"{lab}: U", notes)
        EUE = Ei.T @ Ui @ Ei if Ei.size else np.zeros((N, N))
        APPA = Ab.T @ Pi + Pi @ Ab + alpha * Pi
        ok &= _lmi_check(f"{lab}: {decrease}", (APPA + EUE) * Ss,
                         2 * np.linalg.norm((Ab.T @ Pi) * Ss, 2) + np.linalg.norm(EUE * Ss, 2)
                         + alpha * np.linalg.norm(Pi * Ss, 2), "< 0", tolerance, lmis)
        if W[i] is None:
            if i == 0 or not np.array_equal(P[i][:n, :n], P[0][:n, :n]):
                ok &= _lmi_check(f"{lab}: V > 0", Pi[:n, :n] * Ss[:n, :n],
                                 np.linalg.norm(Pi[:n, :n] * Ss[:n, :n], 2), "> 0", tolerance, lmis)
            if N > n and np.any(Pi[n, :] != 0):
                ok = False
                notes.append(f"{lab}: a global quadratic V must have no affine part")
        else:
            Wi = _clipped(W[i], Ei.shape[0], f"{lab}: W", notes)
            EWE = Ei.T @ Wi @ Ei if Ei.size else np.zeros((N, N))
            ok &= _lmi_check(f"{lab}: V > 0", (Pi - EWE) * Ss,
                             np.linalg.norm(Pi * Ss, 2) + np.linalg.norm(EWE * Ss, 2), "> 0",
                             tolerance, lmis)
    if not ok:
        notes.append("an LMI failed its eigenvalue check")
    # sampling in the cells
    H, S = arrangement(system)
    R = sample_box(system, d, H)
    per_cell = max(20, samples // len(system.cells))
    pts = sample_cells(system, d, R, per_cell, rng)
    vmin, dvmax, total = np.inf, -np.inf, 0
    for i, (c, X) in enumerate(zip(system.cells, pts)):
        lab = f"cell {i}" + (f" ({c.label})" if c.label else "")
        if X.shape[0] == 0:
            ok = False
            notes.append(f"{lab}: no sample points could be placed in the cell")
            continue
        total += X.shape[0]
        Pi = np.asarray(P[i], float)
        N = Pi.shape[0]
        Z = X / d[None, :n]
        nz2 = np.einsum("ij,ij->i", Z, Z) + (N > n) * d[n] ** -2
        Ei = np.asarray(E[i], float).reshape(-1, N)
        if Ei.size:
            Xb = X if N == n else _augment(X)
            scale = np.linalg.norm(Xb, axis=1)[:, None] * np.linalg.norm(Ei, axis=1)[None, :]
            worst = float(np.min((Xb @ Ei.T) / scale))
            if worst < -1e-9:
                ok = False
                notes.append(f"{lab}: E x_bar >= 0 fails on the cell (down to {worst:.3g}): "
                             "not a cell bounding")
        V, dV = values(Pi, c.A, c.a, X)
        vmin = min(vmin, float(np.min(V / nz2)))
        dvmax = max(dvmax, float(np.max((dV + alpha * V) / nz2)))
    if not vmin > 0:
        ok = False
        notes.append(f"V <= 0 at a sampled point (min V/|z|^2 = {vmin:.3g})")
    if not dvmax < 0:
        ok = False
        what = "dV/dt" if alpha == 0 else f"dV/dt + {alpha:g} V"
        notes.append(f"{what} >= 0 at a sampled point (max {what}/|z|^2 = {dvmax:.3g})")
    # continuity on shared facets
    cont = 0.0
    facets = shared_facets(system, H, S)
    per_facet = max(10, per_cell // 4)
    for i, j, k, centre, radius in facets:
        h = H[k, :n]
        Nb = linalg.null_space(h[None, :])
        Y = rng.standard_normal((per_facet, Nb.shape[1]))
        Y *= (radius * rng.random((per_facet, 1)) ** (1.0 / max(1, Nb.shape[1]))
              / np.maximum(np.linalg.norm(Y, axis=1, keepdims=True), 1e-300))
        X = centre[None, :] + Y @ Nb.T
        X = X[np.linalg.norm(X, axis=1) > 0]
        total += X.shape[0]
        Vi = values(np.asarray(P[i], float), system.cells[i].A, system.cells[i].a, X)[0]
        Vj = values(np.asarray(P[j], float), system.cells[j].A, system.cells[j].a, X)[0]
        den = np.maximum(np.maximum(np.abs(Vi), np.abs(Vj)), np.finfo(float).tiny)
        cont = max(cont, float(np.max(np.abs(Vi - Vj) / den)))
    if cont > CONTINUITY_TOLERANCE:
        ok = False
        notes.append(f"V is discontinuous across a shared facet (relative error {cont:.3g})")
    # sliding facets: V must be C^1 there, and decrease along the sliding field
    sliding = sliding_facets(system, H, S)
    centres = {(min(i, j), max(i, j), k): (c, r) for i, j, k, c, r in facets}
    jump = 0.0
    for f in sliding:
        Pp, Pm = (_barred(np.asarray(P[q], float), n) * np.outer(d, d) for q in (f.plus, f.minus))
        B = linalg.null_space((f.hyperplane * d)[None, :])
        den = max(np.linalg.norm(Pp, 2), np.linalg.norm(Pm, 2), np.finfo(float).tiny)
        jump = max(jump, float(np.linalg.norm((Pp - Pm)[:n] @ B, 2) / den))
        k = int(np.argmin(np.linalg.norm(H - f.hyperplane, axis=1)))
        centre, radius = centres.get((min(f.plus, f.minus), max(f.plus, f.minus), k),
                                     (f.witness, 1.0))
        X = _facet_points(f.hyperplane, centre, radius, per_facet, rng)
        X = np.vstack([X, f.witness[None, :]])
        cp, cm = system.cells[f.plus], system.cells[f.minus]
        fp, fm = X @ cp.A.T + cp.a, X @ cm.A.T + cm.a
        php, phm = fp @ f.hyperplane[:n], fm @ f.hyperplane[:n]
        slide = (php * phm < 0) & cp.contains(X) & cm.contains(X) & (np.linalg.norm(X, axis=1) > 0)
        if not np.any(slide):
            continue
        X, fp, fm, php, phm = X[slide], fp[slide], fm[slide], php[slide], phm[slide]
        f0 = (phm[:, None] * fp - php[:, None] * fm) / (phm - php)[:, None]
        Pi = np.asarray(P[f.plus], float)
        Xb = X if Pi.shape[0] == n else _augment(X)
        f0b = f0 if Pi.shape[0] == n else np.hstack([f0, np.zeros((X.shape[0], 1))])
        V = np.einsum("ij,jk,ik->i", Xb, Pi, Xb)
        dV = 2.0 * np.einsum("ij,jk,ik->i", Xb, Pi, f0b)
        Z = X / d[None, :n]
        nz2 = np.einsum("ij,ij->i", Z, Z) + (Pi.shape[0] > n) * d[n] ** -2
        total += X.shape[0]
        worst = float(np.max((dV + alpha * V) / nz2))
        dvmax = max(dvmax, worst)
        if not worst < 0:
            ok = False
            notes.append(f"dV/dt >= 0 along the sliding motion on {f.describe(system)} "
                         f"(max {worst:.3g} relative)")
    if jump > GRADIENT_TOLERANCE:
        ok = False
        notes.append(f"grad V jumps across a facet where sliding is possible (relative {jump:.3g})")
    return Verification(passed=bool(ok), lmi_eigenvalues=lmis, continuity_error=cont,
                        sampled_V_min=vmin, sampled_dV_max=dvmax, samples=int(total),
                        tolerance=tolerance, notes=tuple(notes), seconds=time.perf_counter() - t0,
                        decay_rate=alpha, gradient_jump=jump,
                        sliding_facets=tuple(f.describe(system) for f in sliding))


def _barred(P: np.ndarray, n: int) -> np.ndarray:
    """P as the (n+1) x (n+1) matrix of V = x_bar^T P_bar x_bar."""
    if P.shape[0] == n + 1:
        return P
    out = np.zeros((n + 1, n + 1))
    out[:n, :n] = P
    return out


def _facet_points(hbar: np.ndarray, centre: np.ndarray, radius: float, count: int,
                  rng: np.random.Generator) -> np.ndarray:
    """``count`` points in the ball of ``radius`` about ``centre`` within ``hbar . x_bar = 0``."""
    n = centre.size
    Nb = linalg.null_space(hbar[None, :n])
    Y = rng.standard_normal((count, Nb.shape[1]))
    Y *= (radius * rng.random((count, 1)) ** (1.0 / max(1, Nb.shape[1]))
          / np.maximum(np.linalg.norm(Y, axis=1, keepdims=True), 1e-300))
    return centre[None, :] + Y @ Nb.T
