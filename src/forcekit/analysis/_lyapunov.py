"""Lyapunov certificates of piecewise affine systems by LMIs (PWLTOOL's qstab/pqstab).

:func:`certify` looks for a global quadratic (``method="quadratic"``, as
``qstab``) or a continuous piecewise quadratic (``method="piecewise"``, as
``pqstab``) Lyapunov function of a :class:`PiecewiseAffineSystem` whose
equilibrium is the origin, solving the LMIs of Johansson's Theorem 4.1 with
CVXPY (Clarabel; SCS as fallback), in diagonally scaled coordinates, with the
homogeneous LMIs normalised by a unit margin.  If the LMIs are infeasible the
partition is refined (cells cut by hyperplanes through the equilibrium) up to
``refine`` times.  Whatever the solver reports, the result is called
``certified`` only if an independent check of the returned matrices passes
(:mod:`._verify`).

Outcomes:

* ``"certified"``: the verification passed; every trajectory (the cells cover
  R^n; Filippov solutions sliding on facets included) tends to the origin
  exponentially (Theorem A.1).  With
  ``decay_rate=alpha`` the certificate also proves ``dV/dt <= -alpha V``, so
  ``V(x(t)) <= exp(-alpha t) V(x(0))``; :func:`~._decay_rate.max_decay_rate`
  searches for the largest alpha the LMIs certify.
On a facet where Filippov sliding motion is possible (both fields pointing at
the facet, or both away from it, somewhere on it: :mod:`._sliding`) the cell
conditions alone do not cover the sliding motion when V is only continuous, so
the piecewise method also makes V continuously differentiable across such
facets (Filippov 1988; Shevitz and Paden 1994); a global quadratic V is C^1
anyway.  The cells must cover R^n: a partition with a gap is refused, naming a
point that no cell holds.

* ``"not certified"``: the LMIs are infeasible for the final partition (a
  solver reported infeasibility, possibly at reduced accuracy, and no solver
  returned matrices that verify).  This is inconclusive, never a proof of
  instability: another partition or another kind of Lyapunov function may exist.
* ``"numerical trouble"``: the solvers failed (errors, iteration limits), or
  returned matrices that do not pass the verification, and none reported
  infeasibility.

References
----------
M. Johansson, *Piecewise linear control systems*, PhD thesis, Lund 1999,
Theorems 4.1/4.3; M. Johansson and A. Rantzer, "Computation of
piecewise quadratic Lyapunov functions for hybrid systems", IEEE TAC 43(4),
1998; Henriksson 2000, sec. 5.4, Appendix A and B.3.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy import linalg

from .._core.errors import ParameterError
from . import _polyhedra as poly
from ._lmi_matrices import arrangement, lmi_structure, state_scaling
from ._lmi_problem import build_problem, decode, installed_solvers, solve, solver_installed
from ._pwa import PiecewiseAffineSystem
from ._verify import Verification, verify

__all__ = ["Certificate", "certify", "STATUSES", "METHODS"]

STATUSES = ("certified", "not certified", "numerical trouble")
METHODS = ("quadratic", "piecewise")
FALLBACK_SOLVER = "SCS"


def _lists(mats) -> list | None:
    if mats is None:
        return None
    return [None if m is None else np.asarray(m).tolist() for m in mats]


@dataclass(frozen=True, eq=False)
class Certificate:
    """A (possibly failed) search for a Lyapunov function, with its verification.

    Attributes
    ----------
    status : {'certified', 'not certified', 'numerical trouble'}
    method : {'quadratic', 'piecewise'}
    system : PiecewiseAffineSystem
        The system certified (after refinement, the refined one).
    P : tuple of ndarray
        Per cell, original coordinates: n x n (``V = x^T P x``) for cells with
        the origin, (n+1) x (n+1) (``V = [x;1]^T P [x;1]``) for the others, as
        Johansson; empty if nothing was found.  For 'numerical trouble' these
        may be a solver's matrices that failed the verification (for diagnosis).
    T : ndarray or None
        The piecewise method's T with ``P_bar_i = F_i^T T F_i``.
    solver : dict
        ``name``, ``status``, ``iterations``, ``time`` (s, the solver's own),
        ``objective`` and ``attempts`` (every solver call, in order).
    verification : Verification or None
        The independent check (None if the solvers returned nothing).
    solve_seconds : float
        Wall time of the whole search (assembly, solves and verification).
    refinements : int
        How many times the partition was refined.
    margin : float
        Smallest relative LMI margin of the verification (eigenvalue distance
        from zero over the norm of the LMI's terms); nan without a solution.
    U, W : tuple of ndarray
        S-procedure multipliers (nonnegative, zero diagonal) for ``E``; W is
        None per cell for the quadratic method.
    E, F : tuple of ndarray
        Cell boundings and continuity matrices used (original coordinates).
    scaling : ndarray (n+1,)
        Diagonal state scaling ``x_bar = diag(scaling) z_bar`` of the LMIs.
    notes : tuple of str
        Refinement steps and anything noteworthy.
    decay_rate : float
        The rate alpha (1/s) the LMIs were posed with: a certificate proves
        ``dV/dt <= -alpha V`` (0: plain decrease).
    reason : str
        Why the status is what it is, in one sentence (e.g. the LMIs were
        infeasible after 2 refinements, with the facets where sliding is
        possible named).
    sliding : tuple of str
        The facets of the final partition where sliding is possible (V is made
        C^1 across them).
    """

    status: str
    method: str
    system: PiecewiseAffineSystem
    P: tuple[np.ndarray, ...] = ()
    T: np.ndarray | None = None
    solver: dict = field(default_factory=dict)
    verification: Verification | None = None
    solve_seconds: float = 0.0
    refinements: int = 0
    margin: float = math.nan
    U: tuple = ()
    W: tuple = ()
    E: tuple = ()
    F: tuple = ()
    scaling: np.ndarray | None = None
    notes: tuple[str, ...] = ()
    decay_rate: float = 0.0
    reason: str = ""
    sliding: tuple[str, ...] = ()

    @property
    def certified(self) -> bool:
        """True if a verified Lyapunov function was found."""
        return self.status == "certified"

    def value(self, x: Any) -> np.ndarray:
        """V at the rows of ``x`` (N, n) (or one point); nan outside the cells or without P."""
        X = np.atleast_2d(np.asarray(x, dtype=float))
        out = np.full(X.shape[0], np.nan)
        if not self.P:
            return out if np.ndim(x) > 1 else out[0]
        idx = self.system._indices(X)
        n = self.system.n
        for i, P in enumerate(self.P):
            sel = idx == i
            if np.any(sel):
                Xb = X[sel] if P.shape[0] == n else np.hstack([X[sel], np.ones((sel.sum(), 1))])
                out[sel] = np.einsum("ij,jk,ik->i", Xb, P, Xb)
        return out if np.ndim(x) > 1 else out[0]

    def to_dict(self) -> dict:
        """JSON-friendly mapping (matrices as nested lists)."""
        return {"status": self.status, "method": self.method, "system": self.system.to_dict(),
                "P": _lists(self.P), "T": None if self.T is None else self.T.tolist(),
                "U": _lists(self.U), "W": _lists(self.W), "E": _lists(self.E), "F": _lists(self.F),
                "scaling": None if self.scaling is None else self.scaling.tolist(),
                "solver": self.solver,
                "verification": None if self.verification is None else self.verification.to_dict(),
                "solve_seconds": self.solve_seconds, "refinements": self.refinements,
                "margin": self.margin, "decay_rate": self.decay_rate, "reason": self.reason,
                "sliding": list(self.sliding), "notes": list(self.notes)}


# --- input checks ------------------------------------------------------------------

def check_search_options(method, solver, refine, verify_samples, seed) -> str:
    """The options every certificate search shares, checked; returns the solver's name."""
    if method not in METHODS:
        raise ParameterError(f"method = {method!r}: expected one of {METHODS}")
    if not isinstance(solver, str):
        raise ParameterError(f"solver = {solver!r}: expected a solver name such as 'CLARABEL'")
    for name, val, lo in (("refine", refine, 0), ("verify_samples", verify_samples, 1)):
        if isinstance(val, bool) or not isinstance(val, (int, np.integer)) or val < lo:
            raise ParameterError(f"{name} = {val!r}: expected an integer >= {lo}")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)):
        raise ParameterError(f"seed = {seed!r}: expected an integer")
    name = solver.upper()
    if not solver_installed(name):
        installed = installed_solvers()
        raise ParameterError(f"solver = {solver!r}: not installed; installed CVXPY solvers: "
                             f"{', '.join(installed)}")
    return name


def _check_args(system, method, solver, refine, scaling, verify_samples, seed,
                decay_rate=0.0) -> str:
    if not isinstance(system, PiecewiseAffineSystem):
        raise ParameterError(f"system = {system!r}: expected a PiecewiseAffineSystem")
    if not isinstance(scaling, bool):
        raise ParameterError(f"scaling = {scaling!r}: expected True or False")
    if (isinstance(decay_rate, bool) or not isinstance(decay_rate, (int, float, np.number))
            or not math.isfinite(decay_rate) or decay_rate < 0):
        raise ParameterError(f"decay_rate = {decay_rate!r}: expected a finite number >= 0 (1/s)")
    return check_search_options(method, solver, refine, verify_samples, seed)


def _check_coverage(system: PiecewiseAffineSystem) -> None:
    gap = system.uncovered_point()
    if gap is not None:
        x = ", ".join(f"{v + 0.0:.10g}" for v in gap)
        raise ParameterError(f"the cells do not cover the state space: no cell holds x = [{x}]: "
                             "expected cells whose union is R^n (add the missing cell)")


def _check_equilibrium(system: PiecewiseAffineSystem) -> None:
    inside = [i for i, c in enumerate(system.cells) if c.contains_origin]
    if not inside:
        raise ParameterError("the equilibrium (the origin) lies in no cell of the partition: "
                             "expected the system in coordinates relative to its equilibrium")
    for i in inside:
        a = system.cells[i].a
        if np.any(a != 0):
            raise ParameterError(f"cells[{i}].a = {a.tolist()!r}: the cell contains the origin, so "
                                 "the origin must be its equilibrium (expected a = 0)")


# --- refinement ----------------------------------------------------------------------

def _interior_unstable(system: PiecewiseAffineSystem, decay_rate: float = 0.0) -> int | None:
    """A cell with the origin in its interior whose A + alpha/2 I is not Hurwitz, if any.

    Near the origin V is then one quadratic form of that cell, and
    ``dV/dt <= -alpha V`` there needs every eigenvalue of A left of -alpha/2.
    """
    for i, c in enumerate(system.cells):
        if c.contains_origin and not np.any(c.homogeneous_rows):
            if np.max(np.linalg.eigvals(c.A).real) >= -0.5 * decay_rate:
                return i
    return None


def _candidates(system: PiecewiseAffineSystem, d: np.ndarray):
    """Hyperplanes through the origin: state directions by decreasing spread, then diagonals.

    Spread of state j: sqrt of the j-th diagonal entry of the solution X of
    A_s X + X A_s^T + I = 0 (the stationary covariance under unit white noise,
    scaled coordinates), averaged over the Hurwitz cells containing the origin.
    """
    n = system.n
    dn = d[:n]
    spread = np.zeros(n)
    for c in system.cells:
        if c.contains_origin:
            As = c.A * (dn[None, :] / dn[:, None])
            if np.max(np.linalg.eigvals(As).real) < 0:
                X = linalg.solve_continuous_lyapunov(As, -np.eye(n))
                spread += np.sqrt(np.abs(np.diag(X)))
    order = list(np.argsort(-spread, kind="stable")) if np.any(spread) else list(range(n))
    for j in order:
        h = np.zeros(n + 1)
        h[j] = 1.0
        yield h
    for a_ in range(len(order)):
        for b_ in range(a_ + 1, len(order)):
            j1, j2 = order[a_], order[b_]
            for sgn in (1.0, -1.0):
                h = np.zeros(n + 1)
                h[j1], h[j2] = 1.0 / dn[j1], sgn / dn[j2]
                yield h


def _refined(system: PiecewiseAffineSystem, d: np.ndarray) -> tuple[PiecewiseAffineSystem, np.ndarray] | None:
    H, _ = arrangement(system)
    n = system.n
    for h in _candidates(system, d):
        hn = h / np.linalg.norm(h[:n])
        if H.size and np.any(np.minimum(np.linalg.norm(H - hn, axis=1),
                                        np.linalg.norm(H + hn, axis=1)) < 1e-9):
            continue
        if not any(poly.side(c.G, c.g, hn) == 0 for c in system.cells):
            continue
        return system.split(hn), hn
    return None


def _impossible_note(system: PiecewiseAffineSystem, cell: int, alpha: float) -> str:
    what = "is not Hurwitz" if alpha == 0 else f"has an eigenvalue right of -{alpha / 2:g}"
    label = system.cells[cell].label
    return (f"cell {cell}{f' ({label})' if label else ''} contains the origin in its interior and its matrix {what}, so no "
            "such Lyapunov function exists")


# --- the search ------------------------------------------------------------------------

def _margin(ver: Verification) -> float:
    m = math.inf
    for rec in ver.lmi_eigenvalues.values():
        scale = rec["threshold"] / ver.tolerance
        ev = rec["eigenvalues"]
        m = min(m, (ev[0] if rec["sense"] == "> 0" else -ev[-1]) / scale)
    return float(m) if math.isfinite(m) else math.nan


class _SolverOrder:
    """The solver asked for, then the fallback if it is installed.

    The fallback is looked up only when the iteration reaches it: CVXPY (slow to
    import) is then needed anyway, and a certificate Clarabel settles never loads it.
    """

    def __init__(self, name: str) -> None:
        self.name = name

    def __iter__(self):
        yield self.name
        if self.name != FALLBACK_SOLVER and FALLBACK_SOLVER in installed_solvers():
            yield FALLBACK_SOLVER


def _attempt(system, method, solvers, scaling, verify_samples, seed, decay_rate=0.0):
    """One partition: solve (with fallback) and verify.  Returns (status, parts)."""
    struct = lmi_structure(system)
    d = state_scaling(system, struct.hyperplanes) if scaling else np.ones(system.n + 1)
    problem = build_problem(struct, method, d, decay_rate)
    base = {"d": d, "struct": struct}
    attempts, unverified, infeasible = [], None, None
    for name in solvers:
        res = solve(problem, name)
        attempts.append(dict(res.report, seconds=res.seconds))
        if res.outcome == "infeasible":
            return "not certified", dict(base, report=res.report, attempts=attempts)
        if res.outcome == "feasible":
            m = decode(problem, res.z)
            ver = verify(system, m["P"], m["U"], m["W"], struct.E, d, samples=verify_samples,
                         seed=seed, decay_rate=decay_rate)
            parts = dict(base, report=res.report, attempts=attempts, mats=m, verification=ver)
            if ver.passed:
                return "certified", parts
            unverified = unverified or parts
        elif res.outcome == "infeasible_inaccurate":
            infeasible = infeasible or dict(base, report=res.report)
    # no solver returned matrices that verify
    if infeasible is not None:
        # infeasibility found, if at reduced accuracy, and nothing else verifies: the LMIs
        # gave nothing (inconclusive), not a solver failure
        return "not certified", dict(infeasible, attempts=attempts)
    if unverified is not None:
        return "numerical trouble", dict(unverified, attempts=attempts)
    return "numerical trouble", dict(base, report=res.report, attempts=attempts)


def certify(system: PiecewiseAffineSystem, method: str = "piecewise", *, solver: str = "CLARABEL",
            refine: int = 2, scaling: bool = True, verify_samples: int = 2000,
            seed: int = 0, decay_rate: float = 0.0) -> Certificate:
    """Search for a quadratic or piecewise quadratic Lyapunov function and verify it.

    Parameters
    ----------
    system : PiecewiseAffineSystem
        In coordinates relative to its equilibrium: the origin lies in some
        cell, and every cell containing it has ``a = 0``.
    method : {'piecewise', 'quadratic'}
        'piecewise': continuous piecewise quadratic V (Johansson 1999, Thm 4.1;
        PWLTOOL ``pqstab``); 'quadratic': one quadratic V for all cells, with
        the S-procedure on each cell's decrease condition (``qstab``).
    solver : str
        CVXPY solver; 'CLARABEL' by default, with SCS as fallback when the
        first solver fails or returns matrices that do not verify.
    refine : int
        How many times the partition may be refined when the LMIs are
        infeasible: each time every cell is cut by one more hyperplane through
        the equilibrium (state directions by decreasing spread, then diagonals
        of pairs of states, in scaled coordinates).  A cell with the origin in
        its interior whose matrix has an eigenvalue at or right of -alpha/2
        (alpha the decay rate; non-Hurwitz for alpha = 0) rules out any such V:
        the result is then 'not certified' without solving.
    scaling : bool
        Solve in diagonally scaled coordinates (recommended; the matrices are
        mapped back).
    verify_samples : int
        Number of sample points of the verification (spread over the cells).
    seed : int
        Seed of the verification's sampling.
    decay_rate : float
        alpha >= 0 (1/s): require ``dV/dt <= -alpha V`` on every cell, i.e.
        ``V(x(t)) <= exp(-alpha t) V(x(0))`` (Boyd et al. 1994, sec. 5.1.1).

    Returns
    -------
    Certificate
        ``status`` is 'certified' only if the independent verification passed.

    Raises
    ------
    ParameterError
        Bad arguments, a solver that is not installed, cells that do not cover
        R^n (the message names a point no cell holds), or a system whose
        equilibrium is not the origin of some cell.

    References
    ----------
    Johansson 1999, Thm 4.1; Johansson and Rantzer 1998;
    Henriksson 2000, sec. 5.4 and Appendix B.3 (``qstab``, ``pqstab``).
    """
    name = _check_args(system, method, solver, refine, scaling, verify_samples, seed, decay_rate)
    alpha = float(decay_rate)
    _check_equilibrium(system)
    _check_coverage(system)
    solvers = _SolverOrder(name)
    t0 = time.perf_counter()
    bad = _interior_unstable(system, alpha)
    if bad is not None:
        # proved impossible before any LMI: near the origin V is one quadratic form
        return Certificate(
            status="not certified", method=method, system=system,
            solver={"name": name, "status": "not solved", "iterations": 0, "time": 0.0,
                    "attempts": []},
            solve_seconds=time.perf_counter() - t0, decay_rate=alpha,
            notes=(_impossible_note(system, bad, alpha) + "; the LMIs were not solved",),
            reason=_impossible_note(system, bad, alpha))
    current, notes, rounds = system, [], 0
    all_attempts: list = []
    while True:
        status, parts = _attempt(current, method, solvers, scaling, int(verify_samples), int(seed),
                                 alpha)
        all_attempts += parts["attempts"]
        if status != "not certified" or rounds >= refine:
            break
        step = _refined(current, parts["d"])
        if step is None:
            notes.append("not refined: no candidate hyperplane cuts a cell")
            break
        current, h = step
        rounds += 1
        notes.append(f"refinement {rounds}: cut by the hyperplane {np.round(h, 12).tolist()} "
                     f"({len(current.cells)} cells)")
    report = dict(parts["report"])
    report["attempts"] = all_attempts
    ver = parts.get("verification")
    if ver is not None and not ver.passed:
        notes.append("the solver's matrices did not pass the verification")
    mats = parts.get("mats")
    struct = parts["struct"]
    sliding = tuple(f.describe(current) for f in struct.sliding)
    keep = status == "certified" or mats is not None
    return Certificate(
        status=status, method=method, system=current,
        P=tuple(mats["P"]) if keep and mats else (),
        T=mats["T"] if keep and mats else None,
        solver=report, verification=ver, solve_seconds=time.perf_counter() - t0,
        refinements=rounds, margin=_margin(ver) if ver is not None else math.nan,
        U=tuple(mats["U"]) if keep and mats else (), W=tuple(mats["W"]) if keep and mats else (),
        E=tuple(struct.E), F=tuple(struct.F) if method == "piecewise" else (),
        scaling=parts["d"], notes=tuple(notes) + (ver.notes if ver is not None else ()),
        decay_rate=alpha, sliding=sliding,
        reason=_reason(status, method, rounds, current, sliding, all_attempts, ver, notes))


def _reason(status, method, rounds, system, sliding, attempts, ver, notes) -> str:
    """One sentence saying why the search ended as it did."""
    cells = f"{len(system.cells)} cell{'s' if len(system.cells) != 1 else ''}"
    facets = ""
    if sliding:
        facets = ("; sliding is possible on " + "; ".join(sliding)
                  + (", so V was required to be C^1 there" if method == "piecewise" else ""))
    if status == "certified":
        kind = "piecewise quadratic" if method == "piecewise" else "quadratic"
        return (f"a {kind} Lyapunov function was found and verified "
                f"({cells}, {rounds} refinement{'s' if rounds != 1 else ''}){facets}")
    if status == "not certified":
        stop = next((n for n in notes if n.startswith("not refined")), "")
        return (f"the LMIs are infeasible after {rounds} refinement{'s' if rounds != 1 else ''} "
                f"({cells}{', ' + stop if stop else ''}){facets}; inconclusive, not a proof of "
                "instability")
    if ver is not None and not ver.passed:
        first = ver.notes[0] if ver.notes else "the verification failed"
        return f"the solver's matrices did not pass the verification: {first}{facets}"
    failed = "; ".join(f"{a.get('name')}: {a.get('status')}"
                       + (f" ({a['stopped']})" if a.get("stopped") else "") for a in attempts[-2:])
    return f"the solvers failed ({failed}){facets}"

