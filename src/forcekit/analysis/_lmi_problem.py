"""The LMIs of quadratic and piecewise quadratic stability, as one CVXPY problem.

Piecewise quadratic (Johansson 1999, Thm 4.1; thesis Theorem A.1): find a
symmetric T and symmetric U_i, W_i with nonnegative entries such that
``P_i = F_i^T T F_i`` satisfy, for every cell,

    P_i - E_i^T W_i E_i >= I                       (V > 0 on the cell)
    A_i^T P_i + P_i A_i + E_i^T U_i E_i <= -I      (dV/dt < 0 on the cell)

and, with a decay rate alpha > 0, ``A_i^T P_i + P_i A_i + alpha P_i + ...``
(dV/dt < -alpha V: V decays at least like exp(-alpha t)).  On every facet where
Filippov sliding is possible (:mod:`._sliding`) V is also made continuously
differentiable, by linear equalities on T eliminated like the zero last rows,
so that the cell conditions also cover the sliding motion.

(barred, augmented matrices for cells without the origin; the origin cells'
``P_bar_i`` is constrained to have a zero last row and column, so V is
homogeneous there).  The strict inequalities of the theorem are homogeneous in
(T, U, W), so ``> 0`` is equivalent to ``>= I`` after scaling: a unit margin
replaces a tiny epsilon.  The objective minimises t with ``P_i <= t I``, which
keeps the solution bounded and well conditioned.  U and W have zero diagonals:
a diagonal term ``u_kk (e_k x)^2`` can only hurt.

Quadratic (PWLTOOL ``qstab``; Johansson 1999): one P for all cells,
``P >= I`` and the decrease LMI of every cell with its S-procedure term.

Every LMI is assembled as an explicit affine map ``vec(M) = C z + c`` of one
variable vector z (Kronecker products, no loops over matrix entries).  Clarabel
is handed the conic form of these maps directly (:func:`clarabel_data`: the
data CVXPY would build, entry for entry, so the solution is bit-identical),
which skips CVXPY's canonicalisation, most of a small problem's time; other
solvers go through CVXPY.

References
----------
M. Johansson, *Piecewise linear control systems*, PhD thesis, Lund 1999,
Theorems 4.1 and 4.3; M. Johansson and A. Rantzer, IEEE TAC
43(4):555-559, 1998; Henriksson 2000, Appendix A and B.3.
"""

from __future__ import annotations

import contextlib
import functools
import math
import os
import sys
import threading
import time
import warnings
from dataclasses import dataclass, field

import numpy as np
from scipy import linalg

from ._lmi_matrices import LMIStructure

__all__ = ["LMIProblem", "build_problem", "SolveResult", "solve", "decode", "cvxpy_module", "clarabel_data",
           "installed_solvers", "solver_installed", "solver_output_to_stderr",
           "DIRECT_SOLVERS"]


@functools.cache
def cvxpy_module():
    """CVXPY, imported on first use (it takes a while to import)."""
    import cvxpy
    return cvxpy


@functools.cache
def installed_solvers() -> tuple[str, ...]:
    """CVXPY's installed solvers, asked once (CVXPY probes every solver's import on each call)."""
    return tuple(cvxpy_module().installed_solvers())


def _svec_basis(q: int) -> np.ndarray:
    """D (q^2 x q(q+1)/2): vec(X) = D y for X = sum_{a<=b} y_ab (E_ab + E_ba) (E_aa once)."""
    a, b = np.triu_indices(q)
    D = np.zeros((q * q, a.size))
    cols = np.arange(a.size)
    D[a + q * b, cols] = 1.0
    D[b + q * a, cols] = 1.0
    return D


def _pair_basis(E: np.ndarray) -> np.ndarray:
    """B (N^2 x m(m-1)/2): vec(E^T U E) = B u for U with zero diagonal and U_ab = u (a<b)."""
    m, N = E.shape
    a, b = np.triu_indices(m, 1)
    if a.size == 0:
        return np.zeros((N * N, 0))
    outer = E[a][:, :, None] * E[b][:, None, :]                # (pairs, N, N): e_a e_b^T
    sym = outer + outer.transpose(0, 2, 1)                      # symmetric: any vec order
    return sym.reshape(a.size, N * N).T


def _lyap_op(A: np.ndarray) -> np.ndarray:
    """L with vec(A^T P + P A) = L vec(P) (column-major vec)."""
    N = A.shape[0]
    I = np.eye(N)
    return np.kron(I, A.T) + np.kron(A.T, I)


def _unvec(v: np.ndarray, N: int) -> np.ndarray:
    M = v.reshape(N, N, order="F")
    return 0.5 * (M + M.T)


@dataclass(frozen=True, eq=False)
class LMIProblem:
    """The assembled LMIs in scaled coordinates and how to read a solution back."""

    method: str
    d: np.ndarray                      # scaling of x_bar (n+1,)
    lmis: tuple                        # (name, N, C, c) with vec(M) = C z + c, M >= 0
    nz: int
    nonneg: slice                      # the entries of z that are >= 0 (U's and W's)
    ny: int
    Y: tuple                           # per cell: vec(P_s,i) = Y_i y  (N_i^2 x ny)
    u_slices: tuple                    # per cell: slice of z holding U's pairs
    w_slices: tuple
    E_scaled: tuple                    # per cell: E_s = diag(rE) E diag(d)
    rE: tuple                          # per cell: row normalisation of E diag(d)
    T_map: np.ndarray | None           # vec(T_s) = T_map y (piecewise)
    rF: np.ndarray | None              # row normalisation of F diag(d)
    n: int
    origin: tuple = field(default=())
    decay_rate: float = 0.0
    corner_u_slices: tuple = ()        # per further corner, per cell: slice of z holding its U's


def _c1_rows(struct: LMIStructure, full: list, d: np.ndarray) -> list:
    """Linear conditions on svec(T_s) making V continuously differentiable across sliding facets.

    On a facet in ``hbar . x_bar = 0`` between cells i and j, grad V_i = grad V_j
    iff ``J (P_bar_i - P_bar_j) x_bar = 0`` (J = [I_n 0]) for every x_bar in the
    null space of hbar; in scaled coordinates ``x_bar = diag(d) z_bar``.  Then
    dV/dt along the sliding field (a convex combination of the two cells' fields)
    is the same combination of the cells' decrease rates (Shevitz and Paden 1994;
    Filippov 1988).
    """
    n = d.size - 1
    J = np.eye(n, n + 1)
    rows = []
    for f in struct.sliding:
        B = linalg.null_space((f.hyperplane * d)[None, :])
        rows.append(np.kron(B.T, J) @ (full[f.plus] - full[f.minus]))
    return rows


def build_problem(struct: LMIStructure, method: str, d: np.ndarray,
                  decay_rate: float = 0.0, corners: tuple = ()) -> LMIProblem:
    """Assemble the LMIs of ``method`` ('quadratic' or 'piecewise') for the scaled system.

    ``decay_rate`` alpha >= 0 adds ``alpha P_i`` to every decrease LMI; the
    diagonal scaling is a congruence, so the term scales like P itself.

    ``corners``: the augmented cell matrices (``LMIStructure.Abar``) of further
    systems on the same partition (the corners of a polytope of systems).  The
    Lyapunov function (T, and W) is shared; each further corner adds its own
    decrease LMI per cell with its own multipliers U, placed after all of the
    first system's variables (so a problem without corners is unchanged).
    """
    n = d.size - 1
    dn = d[:n]
    cells = range(len(struct.Abar))
    # scaled cell data
    As, Es, rE = [], [], []
    for i in cells:
        s = dn if struct.origin[i] else d
        As.append(struct.Abar[i] * (s[None, :] / s[:, None]))   # S^-1 A S
        ES = struct.E[i] * s[None, :]
        norms = np.linalg.norm(ES, axis=1) if ES.size else np.zeros(0)
        r = 1.0 / norms if ES.size else np.zeros(0)
        Es.append(ES * r[:, None] if ES.size else ES)
        rE.append(r)
    # parametrisation of the P's by y
    T_map = rF = None
    if method == "piecewise":
        F0 = struct.F[0] * d[None, :]
        rF = 1.0 / np.linalg.norm(F0, axis=1)
        Fs = [F * d[None, :] * rF[:, None] for F in struct.F]
        q = Fs[0].shape[0]
        Dq = _svec_basis(q)
        full = [np.kron(F.T, F.T) @ Dq for F in Fs]             # vec(P_bar_s) per cell
        N1 = n + 1
        last = np.arange(N1) + n * N1                           # entries (r, n) of P_bar
        homog = [full[i][last] for i in cells if struct.origin[i]]
        homog += _c1_rows(struct, full, d)
        Nt = linalg.null_space(np.vstack(homog)) if homog else np.eye(Dq.shape[1])
        T_map = Dq @ Nt
        ny = Nt.shape[1]
        Y = []
        for i in cells:
            K = full[i] @ Nt
            if struct.origin[i]:
                idx = (np.arange(n)[:, None] + N1 * np.arange(n)[None, :]).reshape(-1, order="F")
                K = K[idx]
            Y.append(K)
    else:
        Dn = _svec_basis(n)
        ny = Dn.shape[1]
        J = np.zeros((n + 1, n))
        J[:n, :n] = np.eye(n)
        JJ = np.kron(J, J) @ Dn
        Y = [Dn if struct.origin[i] else JJ for i in cells]
    # variable layout z = [y, u_0, w_0, u_1, w_1, ..., t]
    pos = ny
    u_sl, w_sl, Bs = [], [], []
    for i in cells:
        B = _pair_basis(Es[i])
        Bs.append(B)
        u_sl.append(slice(pos, pos + B.shape[1]))
        pos += B.shape[1]
        wn = B.shape[1] if method == "piecewise" else 0
        w_sl.append(slice(pos, pos + wn))
        pos += wn
    corner_u = []
    for _ in corners:
        sl = []
        for i in cells:
            sl.append(slice(pos, pos + Bs[i].shape[1]))
            pos += Bs[i].shape[1]
        corner_u.append(tuple(sl))
    nz = pos + 1
    it = nz - 1
    lmis = []

    def block(N, y_coef=None, u=None, w=None, t=0.0, const=0.0):
        C = np.zeros((N * N, nz))
        if y_coef is not None:
            C[:, :ny] = y_coef
        if u is not None:
            C[:, u[0]] = u[1]
        if w is not None:
            C[:, w[0]] = w[1]
        C[:, it] = t * np.eye(N).reshape(-1)
        return C, const * np.eye(N).reshape(-1)

    if method == "quadratic":
        C, c = block(n, Dn, const=-1.0)
        lmis.append(("V > 0", n, C, c))
        C, c = block(n, -Dn, t=1.0)
        lmis.append(("P <= t I", n, C, c))
    for i in cells:
        N = As[i].shape[0]
        L = _lyap_op(As[i]) + decay_rate * np.eye(N * N)
        if method == "piecewise":
            C, c = block(N, Y[i], w=(w_sl[i], -Bs[i]), const=-1.0)
            lmis.append((f"cell {i}: V > 0", N, C, c))
            C, c = block(N, -Y[i], t=1.0)
            lmis.append((f"cell {i}: P <= t I", N, C, c))
        C, c = block(N, -L @ Y[i], u=(u_sl[i], -Bs[i]), const=-1.0)
        lmis.append((f"cell {i}: dV/dt < 0", N, C, c))
    for v_, Abar in enumerate(corners, start=1):
        for i in cells:
            s = dn if struct.origin[i] else d
            Asv = Abar[i] * (s[None, :] / s[:, None])
            N = Asv.shape[0]
            L = _lyap_op(Asv) + decay_rate * np.eye(N * N)
            C, c = block(N, -L @ Y[i], u=(corner_u[v_ - 1][i], -Bs[i]), const=-1.0)
            lmis.append((f"corner {v_}, cell {i}: dV/dt < 0", N, C, c))
    nonneg = slice(ny, it)
    return LMIProblem(method=method, d=d, lmis=tuple(lmis), nz=nz, nonneg=nonneg, ny=ny,
                      Y=tuple(Y), u_slices=tuple(u_sl), w_slices=tuple(w_sl), E_scaled=tuple(Es),
                      rE=tuple(rE), T_map=T_map, rF=rF, n=n, origin=tuple(struct.origin),
                      decay_rate=float(decay_rate), corner_u_slices=tuple(corner_u))


@dataclass(frozen=True)
class SolveResult:
    """Raw outcome of one solver call.

    ``outcome``: 'feasible' (optimal, possibly inaccurate: to be verified),
    'infeasible', 'infeasible_inaccurate' or 'trouble' (errors, limits, anything else).
    """

    outcome: str
    report: dict
    z: np.ndarray | None
    seconds: float


#: Wall-clock limit (s) of the first-order fallback SCS: at its tight tolerances it can run
#: its whole iteration budget (25 s on a 17-cell partition); a result at the limit is
#: 'optimal_inaccurate' and still goes through the independent verification.
SCS_TIME_LIMIT = 5.0
_SOLVER_OPTIONS = {
    "CLARABEL": {},
    "SCS": {"eps_abs": 1e-9, "eps_rel": 1e-9, "max_iters": 20_000, "time_limit_secs": SCS_TIME_LIMIT},
}
#: Option name of each solver's time limit (reported with the reason when reached).
_TIME_LIMITS = {"SCS": "time_limit_secs"}
#: Option name and default of each solver's iteration limit.  An 'infeasible_inaccurate'
#: status counts as (reduced-accuracy) infeasibility only if the solver stopped before it:
#: Clarabel's "almost primal infeasible" does, while SCS reports that status when it runs
#: out of iterations.
_ITERATION_LIMITS = {"CLARABEL": ("max_iter", 200), "SCS": ("max_iters", 100_000)}


_STDOUT_LOCK = threading.Lock()


@contextlib.contextmanager
def solver_output_to_stderr():
    """Send everything written to stdout, by Python or by C code on fd 1, to stderr.

    Solvers written in C (SCS, ECOS, ...) print warnings with ``printf``, which
    bypasses ``sys.stdout``; on a command's stdout that chatter would break
    ``--json``.  File descriptor 1 is pointed at fd 2 for the duration (one
    solve at a time per process: the descriptor table is process-wide).
    """
    with _STDOUT_LOCK:
        for stream in (sys.stdout, sys.stderr):
            with contextlib.suppress(Exception):
                stream.flush()
        try:
            saved = os.dup(1)
        except OSError:
            saved = None                                  # no fd 1: nothing can reach it
        try:
            if saved is not None:
                os.dup2(2, 1)
            with contextlib.redirect_stdout(sys.stderr):
                yield
        finally:
            if saved is not None:
                with contextlib.suppress(Exception):
                    sys.stderr.flush()
                os.dup2(saved, 1)
                os.close(saved)


#: Solvers called on :func:`clarabel_data` directly rather than through CVXPY (empty: all
#: through CVXPY, e.g. to simulate a failure of ``cvxpy.Problem.solve``).
DIRECT_SOLVERS = frozenset({"CLARABEL"})


def solve(problem: LMIProblem, solver: str, options: dict | None = None) -> SolveResult:
    """Solve with one CVXPY solver; classify the status without interpreting it further.

    Clarabel is called directly on the conic data of :func:`clarabel_data`,
    which is what CVXPY would hand it, entry for entry (so the iterates and the
    result are bit-identical), without CVXPY's canonicalisation (most of a
    small problem's time).  Any other solver goes through CVXPY.
    """
    opts = dict(_SOLVER_OPTIONS.get(solver, {}))
    opts.update(options or {})
    if solver in DIRECT_SOLVERS and _clarabel_module() is not None:
        return _solve_clarabel(problem, opts)
    return _solve_cvxpy(problem, solver, opts)


def solver_installed(name: str) -> bool:
    """True if ``name`` (upper case) can be used; a direct solver is asked without importing CVXPY."""
    if name in DIRECT_SOLVERS and _clarabel_module() is not None:
        return True
    return name in installed_solvers()


def _outcome(st: str, solver: str, opts: dict, report: dict, has_z: bool) -> str:
    if st in ("optimal", "optimal_inaccurate") and has_z:
        return "feasible"
    if st == "infeasible":
        return "infeasible"
    if (st == "infeasible_inaccurate" and _before_limit(solver, opts, report["iterations"])
            and not report.get("stopped")):
        return "infeasible_inaccurate"
    return "trouble"


def _solve_cvxpy(problem: LMIProblem, solver: str, opts: dict) -> SolveResult:
    cp = cvxpy_module()
    t0 = time.perf_counter()
    z = cp.Variable(problem.nz)
    cons = [cp.reshape(C @ z + c, (N, N), order="F") >> 0 for _, N, C, c in problem.lmis]
    if problem.nonneg.stop > problem.nonneg.start:
        cons.append(z[problem.nonneg] >= 0)
    prob = cp.Problem(cp.Minimize(z[problem.nz - 1]), cons)
    report = {"name": solver, "status": None, "iterations": None, "time": None}
    try:
        with warnings.catch_warnings(), solver_output_to_stderr():
            # "Solution may be inaccurate": the status says so and the result is verified
            warnings.simplefilter("ignore", UserWarning)
            prob.solve(solver=solver, **opts)
    except cp.error.SolverError as e:
        report["status"] = f"solver error: {e}"
        return SolveResult("trouble", report, None, time.perf_counter() - t0)
    except (ValueError, ArithmeticError, np.linalg.LinAlgError) as e:
        report["status"] = f"solver error: {type(e).__name__}: {e}"
        return SolveResult("trouble", report, None, time.perf_counter() - t0)
    stats = prob.solver_stats
    report.update(status=prob.status, iterations=getattr(stats, "num_iters", None),
                  time=getattr(stats, "solve_time", None),
                  objective=None if prob.value is None else float(prob.value))
    _report_limits(report, solver, opts)
    outcome = _outcome(prob.status, solver, opts, report, z.value is not None)
    return SolveResult(outcome, report, None if z.value is None else np.array(z.value),
                       time.perf_counter() - t0)


@functools.cache
def _clarabel_module():
    """Clarabel, imported on first use, or None if it is not installed."""
    try:
        import clarabel
    except ImportError:
        return None
    return clarabel


@functools.cache
def _svec_rows(N: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Entries (a, b) of vec(M) (column-major) paired in Clarabel's svec of an N x N block.

    Row r of the svec is the upper-triangle entry (i, j), i <= j, in column-major
    order; ``a = i + N j`` and ``b = j + N i`` index M_ij and M_ji; ``diag``
    marks i == j.  Kept per N (the blocks of a problem have one or two sizes).
    """
    j, i = np.triu_indices(N)[::-1]
    order = np.lexsort((i, j))                       # column-major: by j, then by i
    i, j = i[order], j[order]
    a, b, diag = i + N * j, j + N * i, i == j
    for arr in (a, b, diag):
        arr.flags.writeable = False
    return a, b, diag


#: Clarabel's svec weight of an off-diagonal pair, as CVXPY forms it: sqrt(2) times the 1/2
#: of the symmetric part (``psd_format_mat``).
_HALF_SQRT2 = np.sqrt(2) * 0.5


def clarabel_data(problem: LMIProblem):
    """The conic data ``(A, b, q, nonneg, psd)`` of the problem for Clarabel.

    Clarabel solves ``min q^T z`` s.t. ``b - A z`` in the product of cones:
    ``nonneg`` nonnegative rows (``z >= 0`` on the multipliers), then one
    scaled upper-triangle PSD cone per LMI (sizes ``psd``), with the symmetric
    part of ``vec(M) = C z + c`` weighted as CVXPY does (``psd_format_mat``:
    diagonal 1, each off-diagonal pair ``sqrt(2)/2 (M_ij + M_ji)``), in the
    order of CVXPY's cone stuffing (nonnegative rows first, the LMIs in
    order), with exact zeros left out of the sparse A.  The test suite checks
    this against CVXPY's ``get_problem_data`` entry for entry.

    References
    ----------
    P. J. Goulart and Y. Chen, "Clarabel: an interior-point solver for conic
    programs with quadratic objectives", arXiv:2405.12762, 2024 (the scaled
    upper-triangle PSD cone); S. Diamond and S. Boyd, "CVXPY: a Python-embedded
    modeling language for convex optimization", JMLR 17(83), 2016.
    """
    nn = problem.nonneg.stop - problem.nonneg.start
    rows_A, rows_b = [], []
    if nn:
        An = np.zeros((nn, problem.nz))
        An[np.arange(nn), np.arange(problem.nonneg.start, problem.nonneg.stop)] = -1.0
        rows_A.append(An)
        rows_b.append(np.zeros(nn))
    for _, N, C, c in problem.lmis:
        a, b, diag = _svec_rows(N)
        Ca = C[a]
        off = ~diag
        Ca[off] = _HALF_SQRT2 * Ca[off] + _HALF_SQRT2 * C[b[off]]
        ca = c[a]
        ca[off] = _HALF_SQRT2 * ca[off] + _HALF_SQRT2 * c[b[off]]
        rows_A.append(-Ca)
        rows_b.append(ca)
    sparse = _sparse_module()
    A = sparse.csc_array(np.vstack(rows_A))
    q = np.zeros(problem.nz)
    q[problem.nz - 1] = 1.0
    return A, np.concatenate(rows_b), q, nn, tuple(N for _, N, _, _ in problem.lmis)


@functools.cache
def _sparse_module():
    from scipy import sparse
    return sparse


#: CVXPY's reading of Clarabel's statuses (``CLARABEL.STATUS_MAP``); any other is an error.
_CLARABEL_STATUS = {"Solved": "optimal", "PrimalInfeasible": "infeasible", "DualInfeasible": "unbounded",
                    "AlmostSolved": "optimal_inaccurate", "AlmostPrimalInfeasible": "infeasible_inaccurate",
                    "AlmostDualInfeasible": "unbounded_inaccurate", "MaxIterations": "user_limit",
                    "MaxTime": "user_limit"}
_SOLUTION_PRESENT = ("optimal", "optimal_inaccurate", "user_limit")


def _solve_clarabel(problem: LMIProblem, opts: dict) -> SolveResult:
    """Clarabel on :func:`clarabel_data`, with the settings and the reading CVXPY applies."""
    clarabel = _clarabel_module()
    t0 = time.perf_counter()
    report = {"name": "CLARABEL", "status": None, "iterations": None, "time": None}
    try:
        A, b, q, nn, psd = clarabel_data(problem)
        cones = ([clarabel.NonnegativeConeT(nn)] if nn else []) + [clarabel.PSDTriangleConeT(N) for N in psd]
        settings = clarabel.DefaultSettings()
        settings.verbose = False
        for key, val in opts.items():
            setattr(settings, key, val)
        P = _sparse_module().csc_array((problem.nz, problem.nz))
        with solver_output_to_stderr():
            sol = clarabel.DefaultSolver(P, q, A, b, cones, settings).solve()
    except (ValueError, ArithmeticError, np.linalg.LinAlgError) as e:
        report["status"] = f"solver error: {type(e).__name__}: {e}"
        return SolveResult("trouble", report, None, time.perf_counter() - t0)
    st = _CLARABEL_STATUS.get(str(sol.status))
    if st is None:                                   # CVXPY raises SolverError here
        report["status"] = ("solver error: Solver 'CLARABEL' failed. Try another solver, or solve "
                            "with verbose=True for more information.")
        return SolveResult("trouble", report, None, time.perf_counter() - t0)
    z = np.array(sol.x, dtype=float) if st in _SOLUTION_PRESENT else None
    if z is not None:
        objective = float(z[problem.nz - 1])         # CVXPY's value: the objective at z
    else:
        objective = math.inf if st.startswith("infeasible") else -math.inf
    report.update(status=st, iterations=sol.iterations, time=sol.solve_time, objective=objective)
    _report_limits(report, "CLARABEL", opts)
    return SolveResult(_outcome(st, "CLARABEL", opts, report, z is not None), report, z,
                       time.perf_counter() - t0)


def _report_limits(report: dict, solver: str, opts: dict) -> None:
    """Add the solver's limits and, if it reached one, ``stopped`` naming it (else None)."""
    limits = {}
    if solver in _ITERATION_LIMITS:
        key, default = _ITERATION_LIMITS[solver]
        limits[key] = int(opts.get(key, default))
    if solver in _TIME_LIMITS and opts.get(_TIME_LIMITS[solver]) is not None:
        limits[_TIME_LIMITS[solver]] = float(opts[_TIME_LIMITS[solver]])
    if solver not in _TIME_LIMITS:
        return                                   # the interior-point solver's record is unchanged
    report["limits"] = limits
    stopped = None
    key = _TIME_LIMITS[solver]
    if key in limits and report.get("time") is not None and report["time"] >= 0.99 * limits[key]:
        stopped = f"time limit of {limits[key]:g} s reached"
    it_key = _ITERATION_LIMITS.get(solver, (None,))[0]
    if it_key in limits and report.get("iterations") is not None and report["iterations"] >= limits[it_key]:
        stopped = f"iteration limit of {limits[it_key]} reached"
    report["stopped"] = stopped


def _before_limit(solver: str, opts: dict, iterations) -> bool:
    if solver not in _ITERATION_LIMITS or iterations is None:
        return False
    key, default = _ITERATION_LIMITS[solver]
    return int(iterations) < int(opts.get(key, default))


def decode(problem: LMIProblem, z: np.ndarray) -> dict:
    """Matrices in the original coordinates from a solution z of the scaled problem.

    Returns P (per cell: n x n for origin cells, (n+1) x (n+1) otherwise), U and
    W (per cell, for the returned E: ``U = diag(rE) U_s diag(rE)``), T (piecewise),
    t, and ``U_corners`` (per further corner of :func:`build_problem`, U per cell).
    """
    n, d = problem.n, problem.d
    y = z[:problem.ny]
    P, U, W = [], [], []
    for i, Yi in enumerate(problem.Y):
        s = d[:n] if problem.origin[i] else d
        N = s.size
        Ps = _unvec(Yi @ y, N)
        P.append(Ps / np.outer(s, s))
        m = problem.E_scaled[i].shape[0]
        r = problem.rE[i]
        for store, sl in ((U, problem.u_slices[i]), (W, problem.w_slices[i])):
            M = np.zeros((m, m))
            vals = z[sl]
            if vals.size:
                a, b = np.triu_indices(m, 1)
                M[a, b] = M[b, a] = vals
            store.append(M * np.outer(r, r) if m else M)
    U_corners = []
    for slices in problem.corner_u_slices:
        Uc = []
        for i, sl in enumerate(slices):
            m = problem.E_scaled[i].shape[0]
            M = np.zeros((m, m))
            vals = z[sl]
            if vals.size:
                a, b = np.triu_indices(m, 1)
                M[a, b] = M[b, a] = vals
            Uc.append(M * np.outer(problem.rE[i], problem.rE[i]) if m else M)
        U_corners.append(Uc)
    T = None
    if problem.T_map is not None:
        q = problem.rF.size
        T = _unvec(problem.T_map @ y, q) * np.outer(problem.rF, problem.rF)
    return {"P": P, "U": U, "W": W if problem.method == "piecewise" else [None] * len(P),
            "T": T, "t": float(z[-1]), "U_corners": U_corners}
