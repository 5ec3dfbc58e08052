"""Robust piecewise quadratic certificates over a box of contact stiffness and damping.

:func:`certify_robust` looks for ONE continuous piecewise quadratic Lyapunov
function of the normalised contact loop ``loop.normalized(k, c)``
(:class:`~._contact_loop.ContactLoop`) that holds for every (k, c) in a box
``[kmin, kmax] x [cmin, cmax]``.  In the normalised coordinates the partition
does not depend on (k, c) and every cell's data ``(A_i, a_i)`` is affine in
them, so the decrease LMI of cell i,

    A_i(k, c)^T P_i + P_i A_i(k, c) + E_i^T U_i E_i < 0,

is affine in the cell data for fixed P_i.  The LMIs are posed at the corners
of the box with the same T (so the same P_i) and the same positivity
multipliers W_i, but the S-procedure multipliers U_i per corner: at an interior
point the convex (bilinear) combination of the corners' multipliers satisfies
the LMI there, because the combination of the corners' cell data is the cell
data at that point (Boyd et al. 1994, sec. 5.1).  V is made C^1 on the union of
the corners' sliding facets, and any refinement of the partition is applied to
every corner alike.  ``V((z - z*(k, c)) / |d(k, c)|)`` then proves that every
trajectory of the loop against any contact in the box tends to its rest point.

The verification is independent of the solver (NumPy only, :mod:`._verify`):
every corner's LMIs and samples checked with the returned matrices; at random
points (k, c) inside the box the LMIs with the interpolated multipliers and
``dV/dt < 0`` at states sampled along the flow of ``loop.normalized(k, c)``;
and the contact cell's matrix Hurwitz on a grid of the box.  ``certified``
only if all of it passes.

``method='polynomial'`` replaces the quadratic forms by a continuous piecewise
polynomial V of even degree found by sum of squares (:mod:`._sos`,
:mod:`._robust_polynomial`); the same corners argument holds for its
identities, which are affine in the cells' fields.

:func:`max_certified_k` bisects for the largest kmax with ``[kmin, kmax]``
certified; the contact cell's Hurwitz limit bounds it (a cell containing the
rest point in its interior must be Hurwitz for any such V to exist).

References
----------
M. Johansson, *Piecewise linear control systems*, PhD thesis, Lund 1999,
Theorem 4.1; M. Johansson and A. Rantzer, "Computation of piecewise quadratic
Lyapunov functions for hybrid systems", IEEE TAC 43(4):555-559, 1998.
S. Boyd, L. El Ghaoui, E. Feron and V. Balakrishnan, *Linear Matrix Inequalities
in System and Control Theory*, SIAM 1994, sec. 5.1 (polytopic systems).
Henriksson 2000, eqs. (5.1), (5.9) and Appendix A.
S. Prajna and A. Papachristodoulou, "Analysis of switched and hybrid systems -
beyond piecewise quadratic methods", Proc. ACC 2003 (``method='polynomial'``).
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .._core.errors import ParameterError
from ._contact_loop import ContactLoop, _interval
from ._lmi_matrices import lmi_structure, state_scaling
from ._lmi_problem import build_problem, decode, installed_solvers, solve
from ._lyapunov import (FALLBACK_SOLVER, Certificate, _check_coverage, _check_equilibrium, _lists, _margin,
                        _refined, check_search_options)
from ._pwa import PiecewiseAffineSystem
from ._verify import Verification, verify

__all__ = ["RobustCertificate", "RobustVerification", "SwitchingWitness", "certify_robust", "KSearch",
           "max_certified_k", "contact_hurwitz_limit", "switching_witness"]

#: Random (k, c) inside the box at which the verification checks the interpolated LMIs.
INTERIOR_POINTS = 6
#: Grid of the box on which the contact cell must be Hurwitz (k values, c values).
HURWITZ_GRID = (201, 5)


@dataclass(frozen=True, eq=False)
class RobustVerification:
    """The independent check of a robust certificate.

    Attributes
    ----------
    passed : bool
        Every check below passed.
    corners : tuple of Verification
        :func:`~._verify.verify` of every corner with its multipliers.
    interior : tuple of (float, float, Verification)
        (k, c, verification) at random points inside the box, with the
        bilinear combination of the corners' multipliers (LMIs, and V, dV/dt
        at states sampled in every cell of ``loop.normalized(k, c)``).
    hurwitz_max_real : float
        Largest real part of an eigenvalue of the contact cell's matrix over
        the grid of the box (must be < 0).
    hurwitz_grid : int
        Number of grid points of that check.
    notes : tuple of str
    seconds : float
    """

    passed: bool
    corners: tuple[Verification, ...]
    interior: tuple = ()
    hurwitz_max_real: float = math.nan
    hurwitz_grid: int = 0
    notes: tuple[str, ...] = ()
    seconds: float = 0.0
    trajectory_rise: float = math.nan
    trajectories: int = 0

    @property
    def sampled_dV_max(self) -> float:
        """Largest relative dV/dt over every corner's and interior point's samples."""
        vals = [v.sampled_dV_max for v in self.corners] + [v.sampled_dV_max for _, _, v in self.interior]
        return float(max(vals)) if vals else math.nan

    def to_dict(self) -> dict:
        """JSON-friendly mapping."""
        return {"passed": self.passed, "corners": [v.to_dict() for v in self.corners],
                "interior": [{"k": k, "c": c, **v.to_dict()} for k, c, v in self.interior],
                "hurwitz_max_real": self.hurwitz_max_real, "hurwitz_grid": self.hurwitz_grid,
                "sampled_dV_max": self.sampled_dV_max, "notes": list(self.notes),
                "seconds": self.seconds, "trajectory_rise": _finite(self.trajectory_rise),
                "trajectories": self.trajectories}


def _finite(x: float):
    """JSON-safe float (None for nan)."""
    return None if not math.isfinite(x) else float(x)


@dataclass(frozen=True, eq=False)
class RobustCertificate:
    """One piecewise quadratic Lyapunov function of the normalised loop for a box of (k, c).

    Attributes
    ----------
    status : {'certified', 'not certified', 'numerical trouble'}
        'certified' only if the independent verification passed.
    k_range, damping_range : tuple of float
        The box ``[kmin, kmax] x [cmin, cmax]`` (N/rad, N s/rad).
    vertices : tuple of (float, float)
        Its distinct corners (k, c), in the order of ``systems`` and ``U``.
    method : {'piecewise', 'quadratic', 'polynomial'}
    systems : tuple of PiecewiseAffineSystem
        ``loop.normalized(k, c)`` at each corner, refined alike.
    P, T, W, E, F
        The shared Lyapunov matrices (as :class:`~._lyapunov.Certificate`,
        coordinates ``xi = (z - z*) / |d|``).
    U : tuple of tuple of ndarray
        The S-procedure multipliers of the decrease LMIs, per corner, per cell.
    scaling : ndarray (n+1,)
        The common diagonal scaling of the LMIs.
    verification : RobustVerification or None
    reason : str
        Why the status is what it is, in one sentence.
    notes : tuple of str
    solve_seconds : float
        Wall time of the whole search (assembly, solves, verification).
    refinements : int
    margin : float
        Smallest relative LMI margin over the corners' verifications.
    solver : dict
        ``name``, ``status``, ``iterations``, ``objective``, ``attempts``.
    witness : SwitchingWitness or None
        A destabilising switching between the corners' contact cells: the proof
        that no single Lyapunov function exists for the box.
    pieces : tuple of RobustCertificate
        For a cover (``max_pieces > 1``, the box not certified by one function):
        the sub-boxes in order of k, each with its own function; the matrices
        above are then empty.
    planes : tuple of ndarray
        The hyperplanes ``h[:n] . xi + h[n] = 0`` of the normalised coordinates
        given with ``planes``, applied to every corner before any refinement.
    polynomial : PolynomialLyapunov or None
        For ``method='polynomial'``: the piecewise polynomial V (the matrices
        above are then empty; ``U``/``W`` hold nothing).
    """

    status: str
    k_range: tuple[float, float]
    damping_range: tuple[float, float]
    vertices: tuple[tuple[float, float], ...]
    method: str = "piecewise"
    systems: tuple[PiecewiseAffineSystem, ...] = ()
    P: tuple[np.ndarray, ...] = ()
    T: np.ndarray | None = None
    U: tuple = ()
    W: tuple = ()
    E: tuple = ()
    F: tuple = ()
    scaling: np.ndarray | None = None
    verification: RobustVerification | None = None
    reason: str = ""
    notes: tuple[str, ...] = ()
    solve_seconds: float = 0.0
    refinements: int = 0
    margin: float = math.nan
    solver: dict = field(default_factory=dict)
    witness: SwitchingWitness | None = None
    pieces: tuple = ()
    planes: tuple = ()
    polynomial: Any = None

    @property
    def certified(self) -> bool:
        """True if a verified robust Lyapunov function was found (one per piece for a cover)."""
        return self.status == "certified"

    def corner(self, index: int = -1) -> Certificate:
        """The certificate of one corner (default the last: kmax, cmax) as a :class:`Certificate`.

        The same V; that corner's system, multipliers and verification.
        """
        if not self.systems:
            raise ParameterError("this robust certificate holds no systems (the search stopped "
                                 "before any was built)")
        i = range(len(self.systems))[index]
        ver = self.verification.corners[i] if (self.verification is not None
                                               and len(self.verification.corners) > i) else None
        return Certificate(status=self.status, method=self.method, system=self.systems[i], P=self.P,
                           T=self.T, solver=self.solver, verification=ver,
                           solve_seconds=self.solve_seconds, refinements=self.refinements,
                           margin=_margin(ver) if ver is not None else math.nan,
                           U=tuple(self.U[i]) if self.U else (), W=self.W, E=self.E, F=self.F,
                           scaling=self.scaling, notes=self.notes, reason=self.reason)

    def to_dict(self) -> dict:
        """JSON-friendly mapping (matrices as nested lists)."""
        return {"status": self.status, "method": self.method, "k_range": list(self.k_range),
                "damping_range": list(self.damping_range),
                "vertices": [list(v) for v in self.vertices],
                "systems": [s.to_dict() for s in self.systems], "P": _lists(self.P),
                "T": None if self.T is None else self.T.tolist(),
                "U": [_lists(u) for u in self.U], "W": _lists(self.W), "E": _lists(self.E),
                "F": _lists(self.F),
                "scaling": None if self.scaling is None else self.scaling.tolist(),
                "verification": None if self.verification is None else self.verification.to_dict(),
                "reason": self.reason, "notes": list(self.notes), "solve_seconds": self.solve_seconds,
                "refinements": self.refinements, "margin": self.margin, "solver": self.solver,
                "witness": None if self.witness is None else self.witness.to_dict(),
                "pieces": [p.to_dict() for p in self.pieces],
                "planes": [np.asarray(h).tolist() for h in self.planes],
                "polynomial": None if self.polynomial is None else self.polynomial.to_dict()}


# --- checks -------------------------------------------------------------------------

def _check(loop, method, solver, refine, verify_samples, seed) -> str:
    if method == "polynomial":
        method = "piecewise"   # the shared options are checked alike
    if not isinstance(loop, ContactLoop):
        raise ParameterError(f"loop = {loop!r}: expected a ContactLoop (analysis.impedance_contact_loop, "
                             "analysis.observer_contact_loop)")
    if loop.discrete:
        raise ParameterError(f"loop.sampling_period = {loop.sampling_period!r}: certify_robust "
                             "certifies continuous loops (expected sampling_period None)")
    return check_search_options(method, solver, refine, verify_samples, seed)


def _check_planes(loop: ContactLoop, planes) -> tuple[np.ndarray, ...]:
    """The extra hyperplanes ``[h, h0]`` (each n + 1 finite numbers, h != 0), as read-only arrays."""
    try:
        rows = [np.array(h, dtype=float) for h in planes]
    except (TypeError, ValueError):
        raise ParameterError(f"planes = {planes!r}: expected a sequence of hyperplanes [h, h0] "
                             f"({loop.n + 1} numbers each)") from None
    out = []
    for i, h in enumerate(rows):
        if h.shape != (loop.n + 1,) or not np.all(np.isfinite(h)) or not np.any(h[:loop.n] != 0):
            raise ParameterError(f"planes[{i}] = {h.tolist()!r}: expected {loop.n + 1} finite numbers "
                                 f"[h, h0] with h != 0 (the plane h . xi + h0 = 0 of the normalised "
                                 "coordinates)")
        h.setflags(write=False)
        out.append(h)
    return tuple(out)


def _grid(lo: float, hi: float, count: int) -> np.ndarray:
    if hi == lo:
        return np.array([lo])
    if lo > 0 and hi / lo > 10:
        g = np.geomspace(lo, hi, count)
    else:
        g = np.linspace(lo, hi, count)
    g[0], g[-1] = lo, hi
    return g


def _hurwitz_scan(loop: ContactLoop, k_range, c_range) -> tuple[float, int, tuple[float, float]]:
    """Largest real eigenvalue of the contact cell over a grid of the box, its size, and where."""
    worst, where, count = -math.inf, (k_range[0], c_range[0]), 0
    points = [(k, c) for k in _grid(*k_range, HURWITZ_GRID[0]) for c in _grid(*c_range, HURWITZ_GRID[1])]
    # one batched LAPACK call: the same eigenvalues as matrix by matrix, without the loop's overhead
    reals = np.max(np.linalg.eigvals(np.stack([loop.contact_matrix(k, c) for k, c in points])).real,
                   axis=1)
    for (k, c), m in zip(points, reals.tolist()):
        count += 1
        if m > worst:
            worst, where = m, (float(k), float(c))
    return worst, count, where


def _weights(vertices, k_range, c_range, k: float, c: float) -> np.ndarray:
    """Bilinear weights of the corners giving (k, c) (they sum to 1, all >= 0)."""
    a = 0.0 if k_range[1] == k_range[0] else (k - k_range[0]) / (k_range[1] - k_range[0])
    b = 0.0 if c_range[1] == c_range[0] else (c - c_range[0]) / (c_range[1] - c_range[0])
    w = np.zeros(len(vertices))
    for kk, wk in ((k_range[0], 1 - a), (k_range[1], a)):
        for cc, wc in ((c_range[0], 1 - b), (c_range[1], b)):
            w[vertices.index((kk, cc))] += wk * wc
    return w


def _split_all(system: PiecewiseAffineSystem, planes) -> PiecewiseAffineSystem:
    for h in planes:
        system = system.split(h)
    return system


#: Dwell times (s) of the periodic switching searched for a destabilising witness.
SWITCHING_DWELLS = np.geomspace(1e-3, 1.0, 48)


@dataclass(frozen=True)
class SwitchingWitness:
    """Periodic switching between two corners' contact cells along which the state grows.

    ``expm(A2 t2) expm(A1 t1)`` has spectral radius ``exp(rate (t1 + t2)) > 1``
    (recomputed with :func:`scipy.linalg.expm`): the contact cells of the box,
    switched every t1, t2 seconds, diverge.  Near the rest point the
    normalised loop is ``xi' = A(k, c) xi`` in the contact cell, and a
    Lyapunov function common to the box decreases along any (k, c)(t) in it,
    so no such function (of any form) exists for the box; a cover by smaller
    boxes (one function each, ``max_pieces``) may still prove every constant
    contact in it stable.
    """

    rate: float
    first: tuple[float, float]
    second: tuple[float, float]
    dwell: tuple[float, float]

    def describe(self) -> str:
        (k1, c1), (k2, c2) = self.first, self.second
        return (f"switching between the contact cells at (k, c) = ({k1:g}, {c1:g}) and ({k2:g}, {c2:g}) "
                f"every {self.dwell[0]:.3g} s and {self.dwell[1]:.3g} s diverges at {self.rate:.3g} 1/s")

    def to_dict(self) -> dict:
        return {"rate": self.rate, "first": list(self.first), "second": list(self.second),
                "dwell": list(self.dwell), "text": self.describe()}


def _transitions(A: np.ndarray, ts: np.ndarray) -> list[np.ndarray]:
    w, V = np.linalg.eig(A)
    Vi = np.linalg.inv(V)
    return [((V * np.exp(w * t)) @ Vi).real for t in ts]


def switching_witness(loop: ContactLoop, vertices) -> SwitchingWitness | None:
    """A destabilising periodic switching between two corners' contact cells, or None if none is found.

    Searches dwell times on a log grid (``SWITCHING_DWELLS``) for every pair of
    corners and confirms the best one with :func:`scipy.linalg.expm`.  None
    proves nothing: the search is a sufficient test of instability only.

    References
    ----------
    D. Liberzon, *Switching in Systems and Control*, Birkhauser 2003, sec. 2.1
    (a common Lyapunov function implies stability under arbitrary switching).
    """
    from scipy.linalg import expm

    ts = SWITCHING_DWELLS
    best = None
    vs = list(vertices)
    for a in range(len(vs)):
        for b in range(a + 1, len(vs)):
            A1, A2 = loop.contact_matrix(*vs[a]), loop.contact_matrix(*vs[b])
            try:
                E1, E2 = _transitions(A1, ts), _transitions(A2, ts)
            except np.linalg.LinAlgError:
                continue
            # R[i, j] = spectral radius of E2[j] E1[i], all pairs in one batched call
            R = np.max(np.abs(np.linalg.eigvals(np.stack(E2)[None, :] @ np.stack(E1)[:, None])), axis=2)
            with np.errstate(divide="ignore"):
                rate = np.log(R) / (ts[:, None] + ts[None, :])
            i, j = np.unravel_index(int(np.argmax(rate)), rate.shape)
            if rate[i, j] > 0 and (best is None or rate[i, j] > best[0]):
                best = (float(rate[i, j]), vs[a], vs[b], float(ts[i]), float(ts[j]))
    if best is None:
        return None
    _, first, second, t1, t2 = best
    rho = float(np.max(np.abs(np.linalg.eigvals(expm(loop.contact_matrix(*second) * t2)
                                                 @ expm(loop.contact_matrix(*first) * t1)))))
    if not rho > 1 + 1e-9:
        return None
    return SwitchingWitness(rate=math.log(rho) / (t1 + t2), first=first, second=second, dwell=(t1, t2))


# --- the search -----------------------------------------------------------------------

def _solve_corners(systems, method, solvers):
    """One partition, every corner: solve the shared LMIs (with fallback).  Returns (status, parts)."""
    structs = [lmi_structure(s) for s in systems]
    d = state_scaling(systems[0], structs[0].hyperplanes, tuple(systems[1:]))
    union, seen = [], set()
    for st in structs:
        for f in st.sliding:
            key = (f.plus, f.minus, tuple(np.round(f.hyperplane, 12)))
            if key not in seen:
                seen.add(key)
                union.append(f)
    struct = dataclasses.replace(structs[0], sliding=tuple(union))
    problem = build_problem(struct, method, d, corners=tuple(st.Abar for st in structs[1:]))
    base = {"d": d, "struct": struct}
    attempts, infeasible = [], None
    for name in solvers:
        res = solve(problem, name)
        attempts.append(dict(res.report, seconds=res.seconds))
        if res.outcome == "infeasible":
            return "not certified", dict(base, report=res.report, attempts=attempts)
        if res.outcome == "feasible":
            return "feasible", dict(base, report=res.report, attempts=attempts,
                                    mats=decode(problem, res.z), problem=problem)
        if res.outcome == "infeasible_inaccurate":
            infeasible = infeasible or dict(base, report=res.report)
    if infeasible is not None:
        return "not certified", dict(infeasible, attempts=attempts)
    return "numerical trouble", dict(base, report=res.report, attempts=attempts)


def _verify_robust(loop, vertices, systems, planes, mats, struct, d, k_range, c_range,
                   samples: int, seed: int) -> RobustVerification:
    t0 = time.perf_counter()
    notes: list[str] = []
    U_all = [mats["U"]] + list(mats["U_corners"])
    corners = []
    for v_, (s, U) in enumerate(zip(systems, U_all)):
        ver = verify(s, mats["P"], U, mats["W"], struct.E, d, samples=samples, seed=seed + v_)
        corners.append(ver)
        if not ver.passed:
            notes.append(f"corner (k, c) = {vertices[v_]}: " + (ver.notes[0] if ver.notes else "failed"))
    ok = all(v.passed for v in corners)
    rng = np.random.default_rng(seed)
    interior = []
    trivial = k_range[0] == k_range[1] and c_range[0] == c_range[1]
    for j in range(0 if trivial else INTERIOR_POINTS):
        k = float(rng.uniform(*k_range)) if k_range[1] > k_range[0] else k_range[0]
        c = float(rng.uniform(*c_range)) if c_range[1] > c_range[0] else c_range[0]
        w = _weights(list(vertices), k_range, c_range, k, c)
        U = [sum(wv * np.asarray(Uv[i], float) for wv, Uv in zip(w, U_all))
             for i in range(len(mats["P"]))]
        s = _split_all(loop.normalized(k, c), planes)
        ver = verify(s, mats["P"], U, mats["W"], struct.E, d, samples=max(1, samples // 2),
                     seed=seed + 1000 + j)
        interior.append((k, c, ver))
        if not ver.passed:
            ok = False
            notes.append(f"inside the box at (k, c) = ({k:.6g}, {c:.6g}): "
                         + (ver.notes[0] if ver.notes else "failed"))
    worst, count, where = _hurwitz_scan(loop, k_range, c_range)
    if not worst < 0:
        ok = False
        notes.append(f"the contact cell is not Hurwitz at (k, c) = ({where[0]:.6g}, {where[1]:.6g}) "
                     f"(eigenvalue real part {worst:.3g})")
    return RobustVerification(passed=bool(ok), corners=tuple(corners), interior=tuple(interior),
                              hurwitz_max_real=float(worst), hurwitz_grid=count, notes=tuple(notes),
                              seconds=time.perf_counter() - t0)


def certify_robust(loop: ContactLoop, k_range, damping_range=(0.0, 0.0), *, method: str = "piecewise",
                   solver: str = "CLARABEL", refine: int = 2, verify_samples: int = 2000,
                   seed: int = 0, max_pieces: int = 1, planes=(), degree: int = 4) -> RobustCertificate:
    """One (piecewise) quadratic or polynomial Lyapunov function of the loop for every contact in a box.

    Parameters
    ----------
    loop : ContactLoop
        A continuous contact loop (:func:`~._contact_loop.impedance_contact_loop`,
        :func:`~._contact_loop.observer_contact_loop`).
    k_range : (float, float)
        Contact stiffness interval ``0 < kmin <= kmax`` (N/rad).
    damping_range : (float, float)
        Contact damping interval ``0 <= cmin <= cmax`` (N s/rad); default no damping.
    method : {'piecewise', 'quadratic', 'polynomial'}
        As :func:`~._lyapunov.certify`, or 'polynomial': a continuous piecewise
        polynomial V of even ``degree`` on the two cells, found by sum of
        squares (:mod:`._sos`; Prajna and Papachristodoulou 2003), for boxes
        without contact damping and without ``planes``; ``refine`` is unused.
    solver : str
        CVXPY solver; SCS is the fallback.
    refine : int
        Refinements of the (shared) partition tried when the LMIs are infeasible
        (hyperplanes through the rest point, as :func:`~._lyapunov.certify`).
    verify_samples : int
        Sample points of each corner's verification.
    seed : int
        Seed of the verification's sampling and of the interior points.
    max_pieces : int
        1 (default): one Lyapunov function for the whole box.  More: when that
        fails, the stiffness interval is halved (geometrically) until every
        piece has its own verified function, with at most ``max_pieces``
        pieces; the result (``pieces``) proves every *constant* contact in the
        box stable, not stability under a stiffness that changes in time.
    planes : sequence of array (n+1,)
        Hyperplanes ``h[:n] . xi + h[n] = 0`` of the normalised coordinates
        ``xi = (z - z*) / |d|`` that cut every corner's partition alike before
        any refinement (for a cover: every piece's).  Fixed in those
        coordinates, they keep the partition independent of (k, c), so the
        corners argument holds as for the two-cell partition (Johansson 1999,
        ch. 4: a finer partition, less conservatism).
    degree : int
        Degree of V for ``method='polynomial'`` (2, 4 or 6; ignored otherwise).

    Returns
    -------
    RobustCertificate
        ``status`` 'certified' only if the independent verification passed
        (of every piece).  Without a certificate, ``witness`` may hold a
        destabilising switching between the corners' contact cells, which
        proves that no single Lyapunov function exists for the box.

    Raises
    ------
    ParameterError
        A bad box (naming it), a discrete loop, a solver that is not installed,
        or a loop whose rest point lies on the surface (no normalisation).

    References
    ----------
    Johansson 1999, Thm 4.1; Boyd et al. 1994, sec. 5.1; Henriksson 2000, Appendix A.
    """
    name = _check(loop, method, solver, refine, verify_samples, seed)
    if isinstance(max_pieces, bool) or not isinstance(max_pieces, (int, np.integer)) or max_pieces < 1:
        raise ParameterError(f"max_pieces = {max_pieces!r}: expected an integer >= 1")
    k_range = _interval("k_range", k_range, positive=True)
    c_range = _interval("damping_range", damping_range, positive=False)
    kw = dict(method=method, solver=name, refine=refine, verify_samples=verify_samples, seed=seed,
              planes=_check_planes(loop, planes))
    if method == "polynomial":
        from ._sos import check_degree

        kw["degree"] = check_degree(degree)
        if kw["planes"]:
            raise ParameterError(f"planes = {planes!r}: method 'polynomial' takes the two cells of the "
                                 "loop (no extra planes)")
        if c_range[1] > 0:
            raise ParameterError(f"damping_range = ({c_range[0]:g}, {c_range[1]:g}): method 'polynomial' "
                                 "certifies undamped contacts only (expected (0, 0)): with damping the "
                                 "field jumps at the surface and sliding is not posed")
    if max_pieces == 1:
        return _one_function(loop, k_range, c_range, **kw)
    return _cover(loop, k_range, c_range, int(max_pieces), kw)


def _one_function(loop, k_range, c_range, *, method, solver, refine, verify_samples,
                  seed, planes=(), degree: int = 4) -> RobustCertificate:
    name = solver
    vertices = tuple(loop.vertices(k_range, c_range))
    t0 = time.perf_counter()
    box = dict(k_range=k_range, damping_range=c_range, vertices=vertices, method=method,
               planes=tuple(planes))
    worst, _, where = _hurwitz_scan(loop, k_range, c_range)
    if not worst < 0:
        # the rest point lies inside the contact cell (or the free cell, which is the same
        # for every contact): near it V is one quadratic form of that cell's matrix
        why = (f"the contact cell is not Hurwitz at (k, c) = ({where[0]:.6g}, {where[1]:.6g}) in the "
               f"box (an eigenvalue with real part {worst:.3g})")
        if loop.rests_in_contact():
            why += ", so no Lyapunov function of this kind exists for the whole box"
        else:
            why += ": the loop bounces off such a contact"
        return RobustCertificate(status="not certified", reason=why + "; the LMIs were not solved",
                                 notes=(why,), solve_seconds=time.perf_counter() - t0,
                                 solver={"name": name, "status": "not solved", "attempts": []}, **box)
    witness = switching_witness(loop, vertices) if len(vertices) > 1 else None
    if witness is not None:
        why = (f"no single Lyapunov function exists for the box: {witness.describe()} (near the rest "
               "point the normalised loop is linear in the contact cell)")
        # the witness switches k in time: a stiffness that stays constant can still be covered
        hint = ("; every constant stiffness of the box may still be certified by pieces "
                "(max_pieces; --max-pieces on the command line)")
        return RobustCertificate(status="not certified", reason=why + "; the LMIs were not solved" + hint,
                                 notes=(why,), witness=witness, solve_seconds=time.perf_counter() - t0,
                                 solver={"name": name, "status": "not solved", "attempts": []}, **box)
    if method == "polynomial":
        from ._robust_polynomial import one_polynomial

        return one_polynomial(loop, k_range, c_range, vertices, degree=degree, solver=name,
                              verify_samples=verify_samples, seed=seed, started=t0)
    # the given planes first: fixed in the normalised coordinates, the same for every corner
    systems = [_split_all(loop.normalized(k, c), planes) for k, c in vertices]
    for s in systems:
        _check_equilibrium(s)
    _check_coverage(systems[0])
    solvers = [name] + ([FALLBACK_SOLVER] if name != FALLBACK_SOLVER
                        and FALLBACK_SOLVER in installed_solvers() else [])
    notes: list[str] = ([f"{len(planes)} given plane{'s' if len(planes) != 1 else ''} "
                         f"({len(systems[0].cells)} cells)"] if planes else [])
    planes = list(planes)
    attempts: list = []
    rounds = 0
    while True:
        status, parts = _solve_corners(systems, method, solvers)
        attempts += parts["attempts"]
        ver = None
        if status == "feasible":
            ver = _verify_robust(loop, vertices, systems, planes, parts["mats"], parts["struct"],
                                 parts["d"], k_range, c_range, int(verify_samples), int(seed))
            status = "certified" if ver.passed else "numerical trouble"
        if status != "not certified" or rounds >= refine:
            break
        step = _refined(systems[0], parts["d"])
        if step is None:
            notes.append("not refined: no candidate hyperplane cuts a cell")
            break
        _, h = step
        planes.append(h)
        systems = [s.split(h) for s in systems]
        rounds += 1
        notes.append(f"refinement {rounds}: cut by the hyperplane {np.round(h, 12).tolist()} "
                     f"({len(systems[0].cells)} cells)")
    mats = parts.get("mats")
    struct = parts["struct"]
    report = dict(parts["report"], attempts=attempts)
    margin = min((_margin(v) for v in ver.corners), default=math.nan) if ver is not None else math.nan
    if ver is not None:
        notes += list(ver.notes)
    return RobustCertificate(
        status=status, systems=tuple(systems),
        P=tuple(mats["P"]) if mats else (), T=mats["T"] if mats else None,
        U=tuple(tuple(u) for u in [mats["U"]] + list(mats["U_corners"])) if mats else (),
        W=tuple(mats["W"]) if mats else (), E=tuple(struct.E),
        F=tuple(struct.F) if method == "piecewise" else (), scaling=parts["d"], verification=ver,
        reason=_reason(status, rounds, systems[0], vertices, ver, attempts, notes),
        notes=tuple(notes), solve_seconds=time.perf_counter() - t0, refinements=rounds,
        margin=float(margin), solver=report, **box)


def _cover(loop, k_range, c_range, max_pieces: int, kw: dict) -> RobustCertificate:
    """Pieces of the stiffness interval, halved geometrically until each is certified."""
    t0 = time.perf_counter()
    todo, done, failed = [k_range], [], None
    while todo:
        lo, hi = todo.pop(0)
        # halving is cheaper than refining: refine only a piece that cannot be halved
        cert = _one_function(loop, (lo, hi), c_range, **dict(kw, refine=0))
        if cert.certified:
            done.append(cert)
            continue
        # a non-Hurwitz contact cell in a piece is final; otherwise halve if the budget allows
        hurwitz = not cert.reason.startswith("the contact cell is not Hurwitz")
        if hurwitz and hi > lo * (1 + 1e-6) and len(done) + len(todo) + 2 <= max_pieces:
            mid = math.sqrt(lo * hi)
            todo[:0] = [(lo, mid), (mid, hi)]
            continue
        if hurwitz and kw["refine"] > 0 and cert.witness is None and kw["method"] != "polynomial":
            cert = _one_function(loop, (lo, hi), c_range, **kw)
            if cert.certified:
                done.append(cert)
                continue
        failed = cert
        break
    pieces = tuple(sorted(done, key=lambda c: c.k_range[0]))
    box = dict(k_range=k_range, damping_range=c_range,
               vertices=tuple(loop.vertices(k_range, c_range)), method=kw["method"],
               planes=tuple(kw["planes"]))
    if failed is None:
        if len(pieces) == 1:
            return dataclasses.replace(pieces[0], solve_seconds=time.perf_counter() - t0)
        why = (f"{len(pieces)} pieces cover the box, each with its own Lyapunov function, verified "
               f"(k: {', '.join(f'[{p.k_range[0]:.6g}, {p.k_range[1]:.6g}]' for p in pieces)}); every "
               "constant contact in the box is stable")
        vers = [p.verification for p in pieces]
        ver = RobustVerification(passed=all(v.passed for v in vers),
                                 corners=tuple(c for v in vers for c in v.corners),
                                 interior=tuple(x for v in vers for x in v.interior),
                                 hurwitz_max_real=max(v.hurwitz_max_real for v in vers),
                                 hurwitz_grid=sum(v.hurwitz_grid for v in vers),
                                 notes=tuple(n for v in vers for n in v.notes),
                                 seconds=sum(v.seconds for v in vers),
                                 trajectory_rise=max((v.trajectory_rise for v in vers), default=math.nan),
                                 trajectories=sum(v.trajectories for v in vers))
        return RobustCertificate(status="certified" if ver.passed else "numerical trouble",
                                 pieces=pieces, reason=why, notes=(why,),
                                 solve_seconds=time.perf_counter() - t0, verification=ver,
                                 margin=min(p.margin for p in pieces), **box)
    why = (f"the piece k in [{failed.k_range[0]:.6g}, {failed.k_range[1]:.6g}] is not certified "
           f"({failed.reason}) and the budget of {max_pieces} pieces is spent or the piece cannot be split")
    return RobustCertificate(status=failed.status, pieces=pieces + (failed,), reason=why, notes=(why,),
                             witness=failed.witness, solve_seconds=time.perf_counter() - t0, **box)


def _reason(status, rounds, system, vertices, ver, attempts, notes) -> str:
    cells = f"{len(system.cells)} cell{'s' if len(system.cells) != 1 else ''}"
    corners = f"{len(vertices)} corner{'s' if len(vertices) != 1 else ''}"
    refs = f"{rounds} refinement{'s' if rounds != 1 else ''}"
    if status == "certified":
        return (f"one Lyapunov function was found for every corner of the box and verified at the "
                f"corners and inside ({cells}, {corners}, {refs})")
    if status == "not certified":
        stop = next((n for n in notes if n.startswith("not refined")), "")
        return (f"the LMIs of the {corners} are infeasible after {refs} ({cells}"
                f"{', ' + stop if stop else ''}); inconclusive, not a proof of instability")
    if ver is not None and not ver.passed:
        return "the solver's matrices did not pass the verification: " + (ver.notes[0] if ver.notes
                                                                           else "failed")
    failed = "; ".join(f"{a.get('name')}: {a.get('status')}" for a in attempts[-2:])
    return f"the solvers failed ({failed})"


# --- the largest certified stiffness -------------------------------------------------------

@dataclass(frozen=True, eq=False)
class KSearch:
    """The largest kmax with ``[kmin, kmax]`` certified, found by bisection.

    Attributes
    ----------
    k_max : float
        Largest certified upper end (nan if even ``[kmin, kmin]`` is not certified).
    k_failed : float
        Smallest upper end tried that was not certified (the Hurwitz limit if none failed).
    hurwitz_limit : float
        The contact cell's Hurwitz limit above kmin (inf if none below ``k_upper``).
    certificate : RobustCertificate
        The certificate of ``[kmin, k_max]`` (or the last failed one).
    solves : int
        Number of robust searches made.
    k_min : float
    damping_range : tuple of float
    """

    k_max: float
    k_failed: float
    hurwitz_limit: float
    certificate: RobustCertificate
    solves: int
    k_min: float
    damping_range: tuple[float, float]

    def to_dict(self) -> dict:
        return {"k_min": self.k_min, "k_max": self.k_max, "k_failed": self.k_failed,
                "hurwitz_limit": self.hurwitz_limit, "solves": self.solves,
                "damping_range": list(self.damping_range)}


def contact_hurwitz_limit(loop: ContactLoop, k_min: float, damping_range=(0.0, 0.0), *,
                          k_upper: float | None = None, rtol: float = 1e-9) -> float:
    """The smallest k > k_min at which the contact cell stops being Hurwitz (for some c in the range).

    A log-spaced scan up to ``k_upper`` (default ``1e6 k_min``) finds the first
    non-Hurwitz point, then bisection narrows it to ``rtol``.  inf if the cell
    stays Hurwitz up to ``k_upper``; ``k_min`` itself if it is not Hurwitz there.
    """
    k_min = _interval("k_range", (k_min, k_min), positive=True)[0]
    c_range = _interval("damping_range", damping_range, positive=False)
    top = 1e6 * k_min if k_upper is None else _interval("k_upper", (k_min, k_upper), positive=True)[1]
    cs = _grid(*c_range, HURWITZ_GRID[1])

    def stable(k: float) -> bool:
        return all(np.max(np.linalg.eigvals(loop.contact_matrix(k, c)).real) < 0 for c in cs)

    if not stable(k_min):
        return k_min
    ks = _grid(k_min, top, 2000) if top > k_min else np.array([k_min])
    lo = k_min
    for k in ks[1:]:
        if not stable(float(k)):
            hi = float(k)
            break
        lo = float(k)
    else:
        return math.inf
    while hi - lo > rtol * hi:
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if stable(mid) else (lo, mid)
    return hi


def max_certified_k(loop: ContactLoop, k_min: float, *, damping_range=(0.0, 0.0),
                    k_upper: float | None = None, rel_tol: float = 0.01, method: str = "piecewise",
                    solver: str = "CLARABEL", refine: int = 2, verify_samples: int = 2000,
                    seed: int = 0, max_pieces: int = 1, planes=(), degree: int = 4) -> KSearch:
    """Bisect for the largest kmax such that ``[k_min, kmax] x damping_range`` is certified.

    The search starts from the contact cell's Hurwitz limit (or ``k_upper`` if
    smaller), which bounds kmax: the rest point lies in the interior of the
    contact cell, whose matrix must be Hurwitz for any such V.  Certification
    of a box implies it of every smaller box with the same lower end, so the
    certified upper ends form an interval and bisection applies.

    Parameters
    ----------
    loop, damping_range, method, solver, refine, verify_samples, seed, max_pieces, planes, degree
        As :func:`certify_robust`.
    k_min : float
        Lower end of the stiffness interval (N/rad), > 0.
    k_upper : float, optional
        Largest kmax to try (default the Hurwitz limit; required when the
        contact cell is Hurwitz for every k, as when the loop rests in free
        space and never touches the surface at rest).
    rel_tol : float
        Stop when ``(k_failed - k_max) <= rel_tol k_max``.

    Returns
    -------
    KSearch

    References
    ----------
    Johansson 1999, Thm 4.1; Boyd et al. 1994, sec. 5.1.
    """
    k_min = _interval("k_min", (k_min, k_min), positive=True)[0]
    c_range = _interval("damping_range", damping_range, positive=False)
    if (isinstance(rel_tol, bool) or not isinstance(rel_tol, (int, float, np.number))
            or not 0 < rel_tol < 1):
        raise ParameterError(f"rel_tol = {rel_tol!r}: expected a number in (0, 1)")
    if k_upper is not None:
        k_upper = _interval("k_upper", (k_min, k_upper), positive=True)[1]
    limit = contact_hurwitz_limit(loop, k_min, c_range,
                                  k_upper=None if k_upper is None else max(k_upper, 1e6 * k_min))
    top = limit if k_upper is None else min(limit, k_upper)
    if not math.isfinite(top):
        raise ParameterError(f"k_upper = None: the contact cell is Hurwitz up to {1e6 * k_min:g} N/rad, "
                             "so give k_upper (the largest kmax to try)")
    kw = dict(method=method, solver=solver, refine=refine, verify_samples=verify_samples, seed=seed,
              max_pieces=max_pieces, planes=planes, degree=degree)
    solves = 0

    def attempt(k: float) -> RobustCertificate:
        nonlocal solves
        solves += 1
        return certify_robust(loop, (k_min, k), c_range, **kw)

    first = attempt(k_min)
    if not first.certified:
        return KSearch(math.nan, k_min, limit, first, solves, k_min, c_range)
    good, good_cert = k_min, first
    cert = attempt(top)          # at the Hurwitz limit itself: refused without solving
    if cert.certified:
        return KSearch(top, limit, limit, cert, solves, k_min, c_range)
    bad = top
    while bad - good > rel_tol * good:
        mid = math.sqrt(good * bad) if bad / good > 4 else 0.5 * (good + bad)
        cert = attempt(mid)
        if cert.certified:
            good, good_cert = mid, cert
        else:
            bad = mid
    return KSearch(good, bad, limit, good_cert, solves, k_min, c_range)
