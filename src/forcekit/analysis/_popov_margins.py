"""The Popov and circle margins of a Lur'e loop: the refined frequency sweep and the KYP/LMI form.

Inside: :func:`popov_sweep` (kmax and the best multiplier on frequencies packed
around the lightly damped poles and zeros, the lower envelope in q maximised
exactly and the frequency minima polished by golden-section search),
:func:`circle_criterion` (the same sweep with q = 0), :func:`popov_lmi` (the
Kalman-Yakubovich-Popov form as a semidefinite programme in CVXPY, on a
normalised realisation) and the solver checks :func:`sdp_solvers` and
:func:`check_solver`.  The method is described in the notes of
:mod:`forcekit.analysis._popov`; the values they return are in
:mod:`forcekit.analysis._lure`.

References
----------
H. K. Khalil, *Nonlinear Systems*, 3rd ed., Prentice Hall 2002, sec. 7.1.1
(the circle criterion) and sec. 7.1.2 (the Popov criterion, the
Lur'e-Postnikov function).  S. Boyd, L. El Ghaoui, E. Feron and
V. Balakrishnan, *Linear Matrix Inequalities in System and Control Theory*,
SIAM 1994, sec. 8.1 (the Popov LMI).  Henriksson 2000, sec. 6.3 and Fig 6.2.
"""

from __future__ import annotations

import math
import time
import warnings
from typing import Any

import numpy as np
from scipy import linalg

from .._core import validate as v
from .._core.errors import ParameterError
from ._lmi_problem import solver_output_to_stderr
from ._lure import INACCURATE, OPTIMAL, TROUBLE, CircleMargin, LureSystem, PopovMargin, _require_hurwitz

__all__ = [
    "popov_sweep",
    "popov_lmi",
    "circle_criterion",
    "check_solver",
]

#: popov_lmi reports kmax = inf when the normalised 1/k (G scaled to unit peak gain) is below this.
INF_TOLERANCE = 1e-7


# --- frequency sweep --------------------------------------------------------------

def _popov_xy(system: LureSystem, w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    G = system.frequency_response(w)
    return G.real, w * G.imag


def default_frequencies(system: LureSystem, n: int = 3000, per_resonance: int = 161) -> np.ndarray:
    """Frequencies for the sweep: log-spaced over the band, packed near resonances.

    The band runs from 1e-4 times the smallest to 1e4 times the largest pole or
    zero magnitude; around every pole or zero with a positive imaginary part
    ``wd`` and real part ``-s`` there are ``per_resonance`` more points over
    ``wd +- 30 s``, densest at ``wd`` (where the curve turns fastest).
    """
    roots = np.concatenate([system.poles, system.zeros])
    mags = np.abs(roots[np.abs(roots) > 0])
    lo = 1e-4 * (mags.min() if mags.size else 1.0)
    hi = 1e4 * (mags.max() if mags.size else 1.0)
    parts = [np.zeros(1), np.geomspace(lo, hi, n)]
    u = np.sinh(np.linspace(-np.arcsinh(30.0), np.arcsinh(30.0), per_resonance))
    for r in roots:
        if r.imag > 0:
            s = max(abs(r.real), 1e-9 * abs(r))
            parts.append(r.imag + s * u)
            parts.append(np.abs(r) + s * u)
    w = np.concatenate(parts)
    return np.unique(w[w >= 0])


def _envelope(X: np.ndarray, Y: np.ndarray, q: float) -> tuple[float, int]:
    """f(q) = min_i X_i - q Y_i and the active index."""
    h = X - q * Y
    i = int(np.argmin(h))
    return float(h[i]), i


def _envelope_max(X: np.ndarray, Y: np.ndarray, q_max: float) -> tuple[float, float]:
    """(q, f(q)) maximising the concave f(q) = min_i X_i - q Y_i over [0, q_max].

    f has slope -Y_i on the piece where line i is active: bisect on the sign of
    the active slope, then intersect the two lines active on either side.
    """
    f0, i0 = _envelope(X, Y, 0.0)
    if Y[i0] >= 0:
        return 0.0, f0
    fm, im = _envelope(X, Y, q_max)
    if Y[im] <= 0:
        return q_max, fm
    lo, hi = 0.0, q_max
    for _ in range(400):
        mid = 0.5 * (lo + hi)
        fmid, i = _envelope(X, Y, mid)
        if Y[i] == 0:
            return mid, fmid
        lo, hi = (mid, hi) if Y[i] < 0 else (lo, mid)
        if hi - lo <= 1e-15 * hi:
            break
    _, a = _envelope(X, Y, lo)
    _, b = _envelope(X, Y, hi)
    q = lo if Y[a] == Y[b] else min(max((X[a] - X[b]) / (Y[a] - Y[b]), lo), hi)
    return float(q), _envelope(X, Y, q)[0]


def _level_end(X: np.ndarray, Y: np.ndarray, inside: float, outside: float, level: float) -> float:
    """The end of {q : f(q) >= level} between ``inside`` (in the set) and ``outside``."""
    if _envelope(X, Y, outside)[0] >= level:
        return outside
    for _ in range(400):
        mid = 0.5 * (inside + outside)
        if _envelope(X, Y, mid)[0] >= level:
            inside = mid
        else:
            outside = mid
        if abs(outside - inside) <= 1e-13 * max(abs(inside), abs(outside)):
            break
    return inside


_GOLD = 0.5 * (3.0 - math.sqrt(5.0))


def _polished_minima(system: LureSystem, q: float, w: np.ndarray, h: np.ndarray,
                     count: int = 8) -> tuple[np.ndarray, np.ndarray]:
    """The ``count`` lowest local minima of h(., q) on the grid w, polished.

    Golden-section search in the grid interval on either side of each minimum,
    all candidates at once (one batched frequency response per step).
    """
    interior = np.flatnonzero((h[1:-1] <= h[:-2]) & (h[1:-1] <= h[2:])) + 1
    cand = np.concatenate([interior, [0, w.size - 1]])
    cand = np.unique(cand[np.argsort(h[cand], kind="stable")][:count])

    def hq(x: np.ndarray) -> np.ndarray:
        X, Y = _popov_xy(system, x)
        return X - q * Y

    a = w[np.maximum(cand - 1, 0)].astype(float)
    b = w[np.minimum(cand + 1, w.size - 1)].astype(float)
    c, d = a + _GOLD * (b - a), b - _GOLD * (b - a)
    fc, fd = hq(c), hq(d)
    for _ in range(200):
        if np.all(b - a <= 1e-14 * np.maximum(b, 1e-300)):
            break
        left = fc <= fd                       # the minimum is in [a, d]
        b = np.where(left, d, b)
        a = np.where(left, a, c)
        c_new = np.where(left, a + _GOLD * (b - a), d)
        d_new = np.where(left, c, b - _GOLD * (b - a))
        f_known = np.where(left, fc, fd)
        x_eval = np.where(left, c_new, d_new)
        f_eval = hq(x_eval)
        fc = np.where(left, f_eval, f_known)
        fd = np.where(left, f_known, f_eval)
        c, d = c_new, d_new
    x = 0.5 * (a + b)
    fx = hq(x)
    better = fx < h[cand]
    return np.where(better, x, w[cand]), np.where(better, fx, h[cand])


def popov_sweep(system: LureSystem, *, frequencies=None, q_max: float | None = None,
                rtol: float = 1e-10, max_iterations: int = 30) -> PopovMargin:
    """kmax and the best multiplier by a refined frequency sweep (see the notes of :mod:`forcekit.analysis._popov`).

    Parameters
    ----------
    system : LureSystem
        The linear part, A Hurwitz.
    frequencies : array_like, optional
        The starting frequencies (rad/s); default :func:`default_frequencies`.
    q_max : float, optional
        Largest multiplier tried (s); default 1e4 over the smallest pole magnitude.
    rtol : float
        Stop when the sampled optimum and the polished minimum agree to this.
    max_iterations : int
        Refinement rounds.

    Returns
    -------
    PopovMargin
        ``kmax = -1 / min_w h(w, q)`` at the returned q, the minimum polished:
        every slope below it is certified with that q.

    References
    ----------
    Khalil 2002, sec. 7.1.2; Henriksson 2000, Fig 6.2.
    """
    _require_hurwitz(system, "popov_sweep")
    t0 = time.perf_counter()
    w = default_frequencies(system) if frequencies is None else np.unique(np.asarray(frequencies, float))
    if w.size < 3 or not np.all(np.isfinite(w)) or w[0] < 0:
        raise ParameterError("frequencies: expected at least 3 finite values >= 0")
    if q_max is None:
        q_max = 1e4 / float(np.abs(system.poles).min())
    X, Y = _popov_xy(system, w)
    q = t = math.nan
    hmin, crit = math.nan, np.empty(0)
    it = 0
    for it in range(1, max_iterations + 1):
        q, t = _envelope_max(X, Y, q_max)
        ws, hs = _polished_minima(system, q, w, X - q * Y)
        hmin = float(hs.min())
        crit = ws[hs <= hmin + 1e-6 * abs(hmin)]
        if hmin >= t - rtol * max(abs(t), 1e-300):
            break
        w = np.concatenate([w, ws])
        order = np.argsort(w, kind="stable")
        w = w[order]
        Xn, Yn = _popov_xy(system, ws)
        X, Y = np.concatenate([X, Xn])[order], np.concatenate([Y, Yn])[order]
    if not math.isfinite(hmin):
        return PopovMargin(math.nan, math.nan, "sweep", TROUBLE, solve_seconds=time.perf_counter() - t0,
                           message="the frequency response is not finite on the sweep")
    if hmin >= 0:
        # every finite slope: report the smallest multiplier that keeps the curve in Re >= 0
        q_best = _level_end(X, Y, q, 0.0, 0.0)
        q_range, at_bound = (q_best, q_max), False
    else:
        # the interval of optimal multipliers (flat optima), and its middle
        level = min(t, hmin) - 1e-9 * abs(min(t, hmin))
        q_range = (_level_end(X, Y, q, 0.0, level), _level_end(X, Y, q, q_max, level))
        at_bound = bool(q_range[1] >= q_max * (1 - 1e-9))
        q_best = q if at_bound else 0.5 * (q_range[0] + q_range[1])
        if q_best != q:
            ws2, hs2 = _polished_minima(system, q_best, w, X - q_best * Y)
            if hs2.min() > hmin:              # keep the better of the two
                hmin = float(hs2.min())
                crit = ws2[hs2 <= hmin + 1e-6 * abs(hmin)]
            else:
                q_best = q
    kmax = math.inf if hmin >= 0 else -1.0 / hmin
    return PopovMargin(kmax=kmax, multiplier=float(q_best), method="sweep", status=OPTIMAL,
                       multiplier_range=(float(q_range[0]), float(q_range[1])),
                       critical_frequencies=v.frozen(np.sort(crit)), multiplier_at_bound=at_bound,
                       solver={"name": "envelope bisection", "frequencies": int(w.size), "q_max": q_max},
                       solve_seconds=time.perf_counter() - t0, iterations=it)


def circle_criterion(system: LureSystem, *, frequencies=None) -> CircleMargin:
    """Circle criterion for the sector [0, k]: ``kmax = -1 / min_w Re G(jw)``.

    For [0, k] the circle degenerates to the half plane Re s <= -1/k, and with G
    Hurwitz the criterion is ``1 + k Re G(jw) > 0`` for all w (Khalil 2002,
    sec. 7.1.1, the case alpha = 0).  The minimum is found on the sweep grid and
    polished.
    """
    _require_hurwitz(system, "circle_criterion")
    w = default_frequencies(system) if frequencies is None else np.unique(np.asarray(frequencies, float))
    X, Y = _popov_xy(system, w)
    ws, hs = _polished_minima(system, 0.0, w, X)
    i = int(np.argmin(hs))
    m = float(hs[i])
    return CircleMargin(kmax=math.inf if m >= 0 else -1.0 / m, frequency=float(ws[i]), min_real=m)


# --- the LMI (KYP) form -------------------------------------------------------------

def sdp_solvers() -> list[str]:
    """The installed CVXPY solvers that handle semidefinite constraints."""
    import cvxpy as cp

    installed = cp.installed_solvers()
    try:
        from cvxpy.reductions.solvers.defines import SOLVER_MAP_CONIC
    except ImportError:  # pragma: no cover - layout of another CVXPY version
        return list(installed)
    return [n for n in installed if n in SOLVER_MAP_CONIC and any(
        "PSD" in c.__name__ for c in SOLVER_MAP_CONIC[n].SUPPORTED_CONSTRAINTS)]


def check_solver(solver: str) -> str:
    """``solver`` upper-cased if CVXPY has it installed and it solves SDPs, else a
    ParameterError naming the installed ones that do."""
    import cvxpy as cp

    name = str(solver).upper()
    usable = sdp_solvers()
    if name not in cp.installed_solvers():
        raise ParameterError(f"solver = {solver!r}: not installed; the installed solvers for "
                             f"semidefinite programmes are {', '.join(usable) or '(none)'}")
    if name not in usable:
        raise ParameterError(f"solver = {solver!r}: installed, but it does not solve semidefinite "
                             f"programmes; the installed ones that do are {', '.join(usable) or '(none)'}")
    return name


def _normalised(system: LureSystem) -> tuple[np.ndarray, np.ndarray, np.ndarray, float, float, np.ndarray]:
    """(A~, B~, C~, w0, alpha, T) with G(s) = alpha G~(s / w0) and x = T x~ (balanced).

    Then (q, k) is a Popov pair for G iff (w0 q, alpha k) is one for G~.
    """
    A, B, C = system.A, system.B, system.C
    w0 = float(np.abs(system.poles).max()) or 1.0
    w = default_frequencies(system, n=400, per_resonance=21)
    alpha = float(np.abs(system.frequency_response(w)).max()) or 1.0
    At, Bt, Ct = A / w0, B / (w0 * alpha), C.copy()
    _, (s, _perm) = linalg.matrix_balance(At, permute=False, separate=True)
    At = At * s[None, :] / s[:, None]
    Bt, Ct = Bt / s, Ct * s
    beta = math.sqrt(np.linalg.norm(Ct) / np.linalg.norm(Bt)) if np.linalg.norm(Bt) > 0 else 1.0
    return At, Bt * beta, Ct / beta, w0, alpha, np.diag(s) * beta


def popov_lmi(system: LureSystem, *, solver: str = "CLARABEL", normalise: bool = True,
              solver_options: dict | None = None) -> PopovMargin:
    """kmax and the best multiplier from the KYP/LMI form (see the notes of :mod:`forcekit.analysis._popov`).

    Minimises g = 1/k over symmetric P, q >= 0, g >= 0 subject to

        [ A^T P + P A            -P B + q A^T C^T + C^T ]
        [ (.)^T                   -2 q C B - 2 g         ]  <= 0,

    on a normalised realisation (time scaled by the largest pole magnitude, G by
    its peak gain, the state balanced); the result is mapped back.

    Parameters
    ----------
    system : LureSystem
        The linear part, A Hurwitz.
    solver : str
        A CVXPY solver for semidefinite programmes (``"CLARABEL"``, ``"SCS"``).
    normalise : bool
        Solve on the normalised realisation (recommended).
    solver_options : dict, optional
        Passed to ``Problem.solve``.

    Returns
    -------
    PopovMargin
        ``status`` 'numerical trouble' (and kmax nan) when the solver fails.

    References
    ----------
    Boyd et al. 1994, sec. 8.1; Khalil 2002, sec. 7.1.2 (the Lur'e-Postnikov function).
    """
    import cvxpy as cp

    _require_hurwitz(system, "popov_lmi")
    name = check_solver(solver)
    t0 = time.perf_counter()
    if normalise:
        A, B, C, w0, alpha, T = _normalised(system)
    else:
        A, B, C, w0, alpha, T = system.A, system.B, system.C, 1.0, 1.0, np.eye(system.order)
    n = A.shape[0]
    P = cp.Variable((n, n), symmetric=True)
    q = cp.Variable(nonneg=True)
    g = cp.Variable(nonneg=True)
    Bc, Cc = B.reshape(n, 1), C.reshape(n, 1)
    off = -P @ Bc + q * (A.T @ Cc) + Cc
    corner = cp.reshape(-2 * q * float(C @ B) - 2 * g, (1, 1), order="C")
    M = cp.bmat([[A.T @ P + P @ A, off], [off.T, corner]])
    prob = cp.Problem(cp.Minimize(g), [0.5 * (M + M.T) << 0])
    info: dict[str, Any] = {"name": name}
    try:
        with warnings.catch_warnings(record=True) as caught, solver_output_to_stderr():
            warnings.simplefilter("always")
            prob.solve(solver=name, **(solver_options or {}))
    except cp.error.SolverError as exc:
        return PopovMargin(math.nan, math.nan, "lmi", TROUBLE, solver={**info, "status": "solver error"},
                           solve_seconds=time.perf_counter() - t0, message=str(exc))
    info["status"] = prob.status
    if caught:
        info["warnings"] = [str(c.message) for c in caught]
    stats = prob.solver_stats
    if stats is not None:
        info.update(iterations=stats.num_iters, solve_time=stats.solve_time)
    if prob.status not in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE) or g.value is None:
        return PopovMargin(math.nan, math.nan, "lmi", TROUBLE, solver=info,
                           solve_seconds=time.perf_counter() - t0,
                           message=f"the solver returned status {prob.status!r}")
    gv, qv = float(g.value), float(q.value)
    # g is 1/(alpha k); q~ = w0 q
    # below the solver's tolerance 1/k~ is zero: every finite slope is certified
    kmax = math.inf if gv <= INF_TOLERANCE else 1.0 / (gv * alpha)
    Ti = np.linalg.inv(T)
    P_orig = Ti.T @ P.value @ Ti
    # a posteriori: the largest eigenvalue of the LMI at the solution, relative to its size
    Mv = np.asarray(M.value, float)
    Mv = 0.5 * (Mv + Mv.T)
    info["lmi_max_eigenvalue"] = float(np.linalg.eigvalsh(Mv)[-1] / max(np.abs(Mv).max(), 1e-300))
    status = OPTIMAL if prob.status == cp.OPTIMAL else INACCURATE
    return PopovMargin(kmax=kmax, multiplier=qv / w0, method="lmi", status=status,
                       multiplier_range=(qv / w0, qv / w0), P=v.frozen(P_orig), solver=info,
                       solve_seconds=time.perf_counter() - t0)
