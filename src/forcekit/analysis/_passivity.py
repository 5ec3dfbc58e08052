"""Passivity of a contact loop's driving-point admittance, and a destabilising environment when it fails.

The environment a robot touches is unknown, but it is (almost always) passive:
it stores and dissipates energy, it does not make it.  Colgate and Hogan (1988)
showed that a robot is stable against *every* passive environment if and only
if its driving-point admittance is passive; this module decides it for a
:class:`~forcekit.analysis.ContactLoop` ``z' = M z + m + f F``.

The port
--------
The environment pushes back with the force F (N) on the arm velocity
``z_v`` (rad/s), its impedance ``F = Z_e(s) z_v`` (a spring ``k/s``, a damper
``c``, a mass ``m s`` and networks of them).  The robot's admittance seen by the
environment, from the force it exerts on the robot (``-F``) to ``z_v``, is::

    Y(s) = -e_v^T (sI - M)^-1 f,         the loop closes as  1 + Y(s) Z_e(s) = 0.

``Y`` is positive real (M Hurwitz and ``Re Y(jw) >= 0`` for every w) if and only
if the loop is stable against every passive Z_e (Colgate and Hogan 1988,
Theorems 1-2): a passive Y and a passive environment have storages whose sum
never grows.  That covers the one-sided spring of :class:`ContactLoop` too: it
is passive, with storage ``k max(0, x)^2 / 2``.

* With ``lever_arm > 0`` f holds the load on the arm (``B_load``) and the
  controller's measured force: the port is the physical one, the contact point's
  force and velocity (the power is ``lever_arm F z_v``).
* With ``lever_arm = 0`` (the thesis' analysis model, (5.8)-(5.9), (6.8)) f is the
  controller's measured-force column only: the arm does not feel the force, the
  "port" is the sensor's force against the arm velocity.  The theorem still holds
  for that interconnection (it is the loop the thesis analyses), but the power
  ``F z_v`` is not a physical power.  There Y has relative degree three (torque to
  arm velocity through the joint's spring), and no such Y is positive real.

Method
------
Sweep: ``Re Y(jw)`` on a log grid over the band of the poles and zeros, packed
around the lightly damped ones, with the lowest minima polished by
golden-section search; the worst frequency and value are reported (the value is
one of Re Y, an upper bound on its minimum).

LMI (positive-real lemma, Khalil 2002, Lemmas 6.2-6.3; Boyd et al. 1994,
sec. 2.7.2), on a realisation normalised in time (largest pole magnitude) and
gain (peak |Y|) and balanced:

* margin: minimise t with ``[[A^T P + P A, P B - C^T], [., -2 t]] <= 0``: Y + t
  is positive real, so ``min Re Y >= -t``.  Given the returned P (shifted by a
  multiple of a Lyapunov solution until ``A^T P + P A < 0``) the smallest such t
  is recomputed by a Schur complement (:func:`margin_bound`), so the sweep's
  value and the LMI's bound bracket the minimum: ``-t <= min Re Y <= Re Y(jw0)``.
* certificate: Y is strictly proper (Y(inf) = 0), where the lemma needs the
  equality ``P B = C^T`` and a non-strict inequality, and ``Y(0) = 0`` whenever the
  position row is the velocity (``z_p' = z_v``: an arm held by a stiffness does
  not drift under a constant force).  Both are built in exactly: P is
  parametrised as ``P0 + N X N^T`` with ``P [B, u] = [C^T, -A^-T C^T]``
  (``u = A^-1 B``; the second column only when Y(0) = 0, it makes
  ``(A^T P + P A) u = 0``, as Re Y(0) = 0 forces), and ``A^T P + P A`` is required
  negative definite, with a margin, on the complement of u.  Feasible only when
  Re Y(jw) > 0 at every finite w > 0 (and at the ends as fast as the structure
  allows), which is sound: a verified solution proves Y positive real, with
  storage ``x^T P x / 2``.  The returned P is checked with NumPy alone: the
  equalities to rounding, the strict eigenvalues, ``P >= 0`` and the identity
  ``Re Y(jw) = -psi^* (A^T P + P A) psi / 2`` on frequencies.

``passive`` is true only if M is Hurwitz, the sweep finds ``Re Y >= 0`` and the
certificate is verified.  When not, the **witness**: at the worst frequency w0,
``Z_e(jw0) = -1/Y(jw0)`` has a positive real part (a damper b) and a reactance
realised by a mass (``X > 0``: ``m = X / w0``) or a spring (``X < 0``:
``k = -X w0``); with that damper the loop has the poles ``+-j w0``, and a
slightly different damper moves them into the right half plane: less damping
when the robot's negative resistance then wins, more when the damper's force,
fed back by the controller, is what pumps energy (the sign of ``ds/db`` at
``j w0`` says which; the thesis' loops, where the force reaches the controller
only, are of the second kind).  The coupled loop's eigenvalues are returned, and an integration of the coupled equations (SciPy's
``solve_ivp``, from the environment's parts, not from the assembled matrix)
confirms the growth.  The witness is attached (bilateral, glued to the arm); a
one-sided contact lets go as the oscillation grows, and the arm bounces.

References
----------
J. E. Colgate and N. Hogan, "Robust control of dynamically interacting systems",
*Int. J. Control* 48(1):65-88, 1988 (coupled stability and passivity).
H. K. Khalil, *Nonlinear Systems*, 3rd ed., Prentice Hall 2002, sec. 6.3,
Lemmas 6.1-6.3 (positive real transfer functions, the Kalman-Yakubovich-Popov
lemma).  S. Boyd, L. El Ghaoui, E. Feron and V. Balakrishnan, *Linear Matrix
Inequalities in System and Control Theory*, SIAM 1994, sec. 2.7.2 (the
positive-real lemma).  A. Rantzer, "On the Kalman-Yakubovich-Popov lemma",
*Systems & Control Letters* 28(1):7-10, 1996 (the strict form without
minimality).
"""

from __future__ import annotations

import math
import time
import warnings
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy import linalg

from .._core import validate as v
from .._core.errors import ParameterError
from ._contact_loop import ContactLoop
from ._lmi_problem import solver_output_to_stderr
from ._lure import LureSystem

__all__ = ["PassiveEnvironment", "PassivityWitness", "PassivityResult", "passivity",
           "driving_point_admittance", "coupled_matrix", "simulate_coupled", "margin_bound", "verify_certificate"]

#: Eigenvalues of M with |Re| below this (times the largest magnitude) lie on the imaginary axis.
MARGINAL_TOLERANCE = 1e-10
#: Re Y >= -SWEEP_TOLERANCE * peak |Y| counts as >= 0 (rounding of the frequency response).
SWEEP_TOLERANCE = 1e-12
#: The certificate's Lyapunov block must clear -CERTIFICATE_MARGIN * its norm.
CERTIFICATE_MARGIN = 1e-9
#: Largest relative residual of the certificate's equalities (rounding only).
EQUALITY_TOLERANCE = 1e-8
#: Sweep and LMI margins must agree to this (relative to the sweep's |margin|) when not passive.
AGREEMENT_RTOL = 1e-3
#: The witness' damping, as multiples of the damper b that puts the poles on the axis: more
#: damping, less damping (tried first in the direction the poles cross).
WITNESS_DAMPING = ((1.25, 1.6, 2.5, 4.0), (0.8, 0.6, 0.4, 0.0))


# --- the environment -------------------------------------------------------------------

@dataclass(frozen=True)
class PassiveEnvironment:
    """A passive mechanical environment at the contact: ``Z_e(s) = m s + c + k / s + sum_i Maxwell_i``.

    Parameters
    ----------
    mass : float
        m >= 0 (N s^2/rad): moves with the arm.
    damping : float
        c >= 0 (N s/rad).
    stiffness : float
        k >= 0 (N/rad), on the arm position relative to the rest point.
    maxwell : tuple of (k_i, c_i)
        Springs k_i > 0 in series with dampers c_i > 0 (impedance
        ``k_i c_i / (c_i s + k_i)``), each in parallel with the rest.
    """

    mass: float = 0.0
    damping: float = 0.0
    stiffness: float = 0.0
    maxwell: tuple[tuple[float, float], ...] = ()

    def __post_init__(self) -> None:
        for name in ("mass", "damping", "stiffness"):
            object.__setattr__(self, name, v.nonnegative(f"PassiveEnvironment.{name}", getattr(self, name)))
        branches = []
        for i, pair in enumerate(self.maxwell):
            try:
                ki, ci = (float(x) for x in pair)
            except (TypeError, ValueError):
                raise ParameterError(f"PassiveEnvironment.maxwell[{i}] = {pair!r}: expected a pair "
                                     "(stiffness, damping)") from None
            branches.append((v.positive(f"PassiveEnvironment.maxwell[{i}] stiffness", ki),
                             v.positive(f"PassiveEnvironment.maxwell[{i}] damping", ci)))
        object.__setattr__(self, "maxwell", tuple(branches))

    def impedance(self, s) -> np.ndarray:
        """Z_e(s) (N s/rad) at complex frequencies s."""
        s = np.asarray(s, complex)
        with np.errstate(divide="ignore", invalid="ignore"):
            z = self.mass * s + self.damping + (self.stiffness / s if self.stiffness else 0.0)
            for ki, ci in self.maxwell:
                z = z + ki * ci / (ci * s + ki)
        return z

    def describe(self) -> str:
        parts = [f"{label} {value:.6g} {unit}" for label, value, unit in (
            ("mass", self.mass, "N s^2/rad"), ("damper", self.damping, "N s/rad"),
            ("spring", self.stiffness, "N/rad")) if value]
        parts += [f"spring {ki:.6g} N/rad in series with damper {ci:.6g} N s/rad" for ki, ci in self.maxwell]
        return ", ".join(parts) or "nothing (free space)"

    def to_dict(self) -> dict[str, Any]:
        return {"mass": self.mass, "damping": self.damping, "stiffness": self.stiffness,
                "maxwell": [list(p) for p in self.maxwell]}


def _continuous(loop: Any, who: str) -> ContactLoop:
    if not isinstance(loop, ContactLoop):
        raise ParameterError(f"{who}: loop = {type(loop).__name__}: expected a ContactLoop "
                             "(forcekit.analysis.impedance_contact_loop, observer_contact_loop)")
    if loop.discrete:
        raise ParameterError(f"{who}: the loop is sampled (sampling_period = {loop.sampling_period:g} s): "
                             "expected a continuous ContactLoop")
    return loop


def driving_point_admittance(loop: ContactLoop) -> LureSystem:
    """``Y(s) = -e_v^T (sI - M)^-1 f`` as a realisation ``(A, B, C) = (M, -f, e_v)`` (rad/(N s))."""
    loop = _continuous(loop, "driving_point_admittance")
    e = np.zeros(loop.n)
    e[loop.velocity] = 1.0
    return LureSystem(loop.M, -loop.force_input, e, name=f"driving-point admittance of {loop.description}")


def _env_parts(loop: ContactLoop, env: PassiveEnvironment) -> tuple[np.ndarray, float, np.ndarray, np.ndarray]:
    """(row g of F = (g^T z + sum F_i) / den, den, Maxwell k_i, c_i)."""
    fv = float(loop.force_input[loop.velocity])
    den = 1.0 - env.mass * fv
    if den <= 0:
        raise ParameterError(f"environment mass {env.mass:g}: the force enters the arm's acceleration "
                             f"with gain {fv:g}, so the coupled loop has no solution (1 - m f_v = {den:g} <= 0)")
    g = np.zeros(loop.n)
    g[loop.position] += env.stiffness
    g[loop.velocity] += env.damping
    g += env.mass * loop.M[loop.velocity]
    ks = np.array([p[0] for p in env.maxwell], float)
    cs = np.array([p[1] for p in env.maxwell], float)
    return g, den, ks, cs


def coupled_matrix(loop: ContactLoop, environment: PassiveEnvironment) -> np.ndarray:
    """The loop attached to the environment, in deviations from the rest point: ``[z; F_i]' = A [z; F_i]``.

    ``F = Z_e z_v`` with the spring on the arm position (as the contact of
    :class:`ContactLoop`), the mass through the arm's acceleration (an algebraic
    loop, solved) and one state per Maxwell branch (its force).
    """
    loop = _continuous(loop, "coupled_matrix")
    g, den, ks, cs = _env_parts(loop, environment)
    n, q = loop.n, ks.size
    f = loop.force_input
    row = np.concatenate([g, np.ones(q)]) / den          # F as a function of [z; F_i]
    A = np.zeros((n + q, n + q))
    A[:n, :n] = loop.M
    A[:n] += np.outer(f, row)
    for i in range(q):
        A[n + i, loop.velocity] = ks[i]
        A[n + i, n + i] = -ks[i] / cs[i]
    return A


def simulate_coupled(loop: ContactLoop, environment: PassiveEnvironment, duration: float, *,
                     seed: int = 0, samples: int = 401) -> dict[str, np.ndarray]:
    """Integrate the attached loop from a random unit deviation (SciPy ``solve_ivp``, LSODA).

    The right-hand side is built from the parts (the loop's ``M``, ``f`` and the
    environment's force law), not from :func:`coupled_matrix`, so it checks it.

    Returns
    -------
    dict
        ``t`` (s), ``norm`` (the state norm at t), ``rate`` (1/s: the slope of
        log norm over the second half, least squares), ``growth`` (norm at the end
        over norm at the start).
    """
    from scipy.integrate import solve_ivp

    loop = _continuous(loop, "simulate_coupled")
    duration = v.positive("duration", duration)
    M, f, n = loop.M, loop.force_input, loop.n
    p, vel = loop.position, loop.velocity
    env = environment
    ks = np.array([b[0] for b in env.maxwell], float)
    cs = np.array([b[1] for b in env.maxwell], float)
    fv = float(f[vel])
    den = 1.0 - env.mass * fv
    if den <= 0:
        _env_parts(loop, env)                              # raises the explained error

    mass, damping, stiffness, relax = env.mass, env.damping, env.stiffness, ks / cs

    def rhs(_t: float, x: np.ndarray) -> np.ndarray:
        z, branch = x[:n], x[n:]
        free = M @ z
        # F = m z_v' + c z_v + k z_p + sum F_i, with z_v' = free_v + f_v F
        F = (mass * free[vel] + damping * z[vel] + stiffness * z[p] + float(np.sum(branch))) / den
        return np.concatenate([free + f * F, ks * z[vel] - relax * branch])

    rng = np.random.default_rng(seed)
    x0 = rng.standard_normal(n + ks.size)
    x0 /= np.linalg.norm(x0)
    t = np.linspace(0.0, duration, samples)
    # implicit: the loops are stiff (the joint's modes at ~1e2 rad/s, the observer's and the
    # reference filter's faster ones) while the witness grows slowly
    sol = solve_ivp(rhs, (0.0, duration), x0, method="LSODA", t_eval=t, rtol=1e-8, atol=1e-12)
    if not sol.success:
        raise ParameterError(f"simulate_coupled: the integration failed ({sol.message})")
    norm = np.linalg.norm(sol.y, axis=0)
    half = t >= 0.5 * duration
    rate = float(np.polyfit(t[half], np.log(norm[half]), 1)[0])
    return {"t": sol.t, "norm": norm, "rate": rate, "growth": float(norm[-1] / norm[0])}


# --- results ------------------------------------------------------------------------------

@dataclass(frozen=True, eq=False)
class PassivityWitness:
    """A passive environment that destabilises the loop.

    Attributes
    ----------
    environment : PassiveEnvironment
    frequency : float
        w0 (rad/s): the violating frequency it was built from.
    eigenvalues : ndarray
        Of the attached loop (:func:`coupled_matrix`); some have Re > 0.
    growth_rate : float
        Their largest real part (1/s).
    simulated_rate : float
        The growth rate of the state norm in the integration (1/s).
    simulated_growth : float
        The norm at the end over the start.
    duration : float
        How long it was integrated (s).
    confirmed : bool
        The integration grew by more than 100 at a rate within 10 % of growth_rate.
    """

    environment: PassiveEnvironment
    frequency: float
    eigenvalues: np.ndarray
    growth_rate: float
    simulated_rate: float
    simulated_growth: float
    duration: float
    confirmed: bool

    def to_dict(self) -> dict[str, Any]:
        eig = np.asarray(self.eigenvalues)
        return {"environment": self.environment.to_dict(), "describe": self.environment.describe(),
                "frequency": self.frequency, "growth_rate": self.growth_rate,
                "eigenvalues": [[float(z.real), float(z.imag)] for z in eig],
                "simulated_rate": self.simulated_rate, "simulated_growth": _finite(self.simulated_growth),
                "duration": self.duration, "confirmed": self.confirmed}


@dataclass(frozen=True, eq=False)
class PassivityResult:
    """Whether a contact loop's driving-point admittance is passive (see :mod:`._passivity`).

    Attributes
    ----------
    passive : bool
        M Hurwitz, the sweep finds Re Y >= 0 and the positive-real certificate is verified.
    agree : bool
        The sweep and the LMI give the same verdict (and, when not passive, the
        same margin to AGREEMENT_RTOL).
    hurwitz : bool
        The loop in free space (M) is Hurwitz.
    margin : float
        min Re Y(jw) found by the sweep (rad/(N s)); < 0: not passive.
    frequency : float
        Where (rad/s).
    lmi_margin : float
        -t of the margin LMI, recomputed from its P: a lower bound on min Re Y (nan if unsolved).
    certificate : ndarray or None
        P of the storage ``x^T P x / 2`` (original coordinates) when verified.
    verification : dict
        The certificate's independent checks.
    witness : PassivityWitness or None
        A destabilising passive environment when not passive.
    reason : str
    description : str
        The loop.
    frequencies : int
        Frequencies evaluated by the sweep.
    solver : dict
    solve_seconds : float
    """

    passive: bool
    agree: bool
    hurwitz: bool
    margin: float
    frequency: float
    lmi_margin: float
    certificate: np.ndarray | None
    verification: dict
    witness: PassivityWitness | None
    reason: str
    description: str = ""
    frequencies: int = 0
    solver: dict = field(default_factory=dict)
    solve_seconds: float = 0.0

    @property
    def status(self) -> str:
        if self.passive:
            return "passive"
        return "not passive" if self.agree else "not certified"

    def to_dict(self) -> dict[str, Any]:
        """JSON-friendly mapping (no NaN: unknown numbers are None)."""
        return {"status": self.status, "passive": self.passive, "agree": self.agree,
                "hurwitz": self.hurwitz, "margin": _finite(self.margin), "frequency": _finite(self.frequency),
                "lmi_margin": _finite(self.lmi_margin),
                "certificate": None if self.certificate is None else np.asarray(self.certificate).tolist(),
                "verification": _plain(self.verification),
                "witness": None if self.witness is None else self.witness.to_dict(),
                "reason": self.reason, "description": self.description, "frequencies": self.frequencies,
                "solver": _plain(self.solver), "solve_seconds": self.solve_seconds}


def _finite(x: Any) -> float | None:
    try:
        x = float(x)
    except (TypeError, ValueError):
        return None
    return x if math.isfinite(x) else None


def _plain(obj: Any) -> Any:
    if isinstance(obj, dict):
        return {str(k): _plain(x) for k, x in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_plain(x) for x in obj]
    if isinstance(obj, np.ndarray):
        return _plain(obj.tolist())
    if isinstance(obj, (bool, np.bool_)):
        return bool(obj)
    if isinstance(obj, (int, np.integer)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        return _finite(obj)
    return obj


# --- the sweep ------------------------------------------------------------------------------

def _grid(Y: LureSystem, n: int = 3000, per_resonance: int = 161) -> np.ndarray:
    """Log-spaced over the band of the poles and zeros, packed around the lightly damped ones."""
    poles = Y.poles
    scale = float(np.abs(poles).max()) or 1.0
    roots = np.concatenate([poles, Y.zeros])
    roots = roots[np.isfinite(roots) & (np.abs(roots) > 1e-9 * scale)]
    mags = np.abs(roots)
    lo, hi = 1e-4 * mags.min(), 1e4 * mags.max()
    parts = [np.zeros(1), np.geomspace(lo, hi, n)]
    u = np.sinh(np.linspace(-np.arcsinh(30.0), np.arcsinh(30.0), per_resonance))
    for r in roots:
        if r.imag > 0:
            s = max(abs(r.real), 1e-9 * abs(r))
            parts += [r.imag + s * u, abs(r) + s * u]
    w = np.concatenate(parts)
    return np.unique(w[w >= 0])


def _sweep(Y: LureSystem, frequencies) -> tuple[float, float, float, int]:
    """(min Re Y, its frequency, peak |Y|, frequencies evaluated)."""
    from ._popov_margins import _polished_minima

    w = _grid(Y) if frequencies is None else np.unique(np.asarray(frequencies, float))
    if w.size < 3 or not np.all(np.isfinite(w)) or w[0] < 0:
        raise ParameterError(f"frequencies: expected at least 3 finite values >= 0 (rad/s), got {w.size}")
    G = Y.frequency_response(w)
    ws, hs = _polished_minima(Y, 0.0, w, G.real)
    i = int(np.argmin(hs))
    return float(hs[i]), float(ws[i]), float(np.abs(G).max()), int(w.size + 400 * ws.size)


# --- the LMIs ----------------------------------------------------------------------------------

def _normalised(Y: LureSystem) -> tuple[np.ndarray, np.ndarray, np.ndarray, float, float, np.ndarray]:
    """(A~, B~, C~, w0, alpha, back): Y(s) = alpha Y~(s / w0) in balanced states.

    ``back`` maps a storage of Y~ to one of Y: ``P = back P~ back`` (P B = C^T
    whenever P~ B~ = C~^T).
    """
    A, B, C = Y.A, Y.B, Y.C
    w0 = float(np.abs(Y.poles).max()) or 1.0
    wgrid = _grid(Y, n=400, per_resonance=21)
    alpha = float(np.abs(Y.frequency_response(wgrid)).max()) or 1.0
    At, Bt, Ct = A / w0, B / (w0 * alpha), C.copy()
    _, (s, _perm) = linalg.matrix_balance(At, permute=False, separate=True)
    At = At * s[None, :] / s[:, None]
    Bt, Ct = Bt / s, Ct * s
    beta = math.sqrt(np.linalg.norm(Ct) / np.linalg.norm(Bt)) if np.linalg.norm(Bt) > 0 else 1.0
    # B~ = beta D^-1 B / (w0 alpha), C~ = C D / beta (D = diag(s)): P = beta^2/(w0 alpha) D^-1 P~ D^-1
    back = np.diag(1.0 / s) * (beta / math.sqrt(w0 * alpha))
    return At, Bt * beta, Ct / beta, w0, alpha, back


#: Tighter than Clarabel's defaults: the margin's bound is recomputed from P, whose LMI
#: residual sets how far that bound falls below the optimum.
_TIGHT = {"CLARABEL": {"tol_gap_abs": 1e-10, "tol_gap_rel": 1e-10, "tol_feas": 1e-10}}


def _solve(prob, name: str, info: dict, options: dict | None = None) -> bool:
    import cvxpy as cp

    try:
        with warnings.catch_warnings(), solver_output_to_stderr():
            warnings.simplefilter("ignore")
            prob.solve(solver=name, **(options or {}))
    except cp.error.SolverError as exc:
        info["status"] = f"solver error: {exc}"
        return False
    info["status"] = prob.status
    return prob.status in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE)


def margin_bound(A: np.ndarray, B: np.ndarray, C: np.ndarray, P: np.ndarray) -> tuple[float, float]:
    """(t, delta): ``C (sI - A)^-1 B + t`` is positive real, proved by ``P + delta P_L``.

    The smallest t with ``[[Q, S], [S^T, -2 t]] <= 0`` (``Q = A^T P + P A``,
    ``S = P B - C^T``) is ``-S^T Q^-1 S / 2`` once Q < 0 (Schur complement).  A
    solver's P makes Q negative only to its tolerance, so P is first moved by the
    smallest tried multiple delta of ``P_L`` (``A^T P_L + P_L A = -I``) that makes Q
    negative definite; every such P gives a valid bound, the least is returned
    (inf if none).
    """
    n = A.shape[0]
    P = 0.5 * (P + P.T)
    PL = linalg.solve_continuous_lyapunov(A.T, -np.eye(n))
    Q = A.T @ P + P @ A
    top = max(0.0, float(np.linalg.eigvalsh(Q)[-1]))
    floor = 1e-13 * float(np.linalg.norm(Q, 2))
    best, best_delta = math.inf, math.nan
    for factor in (1.001, 1.01, 1.1, 2.0, 10.0, 100.0, 1e3):
        delta = top * factor + floor
        Pd = P + delta * PL
        Qd = A.T @ Pd + Pd @ A
        if np.linalg.eigvalsh(Qd)[-1] >= 0:
            continue
        S = Pd @ B - C
        t = -0.5 * float(S @ np.linalg.solve(Qd, S))
        if t < best:
            best, best_delta = t, delta
    return best, best_delta


def _margin_lmi(A: np.ndarray, B: np.ndarray, C: np.ndarray, name: str) -> tuple[float, dict]:
    """-t (normalised) of the smallest t with Y~ + t positive real, recomputed from P; nan if unsolved."""
    import cvxpy as cp

    n = A.shape[0]
    P = cp.Variable((n, n), symmetric=True)
    t = cp.Variable()
    off = P @ B.reshape(n, 1) - C.reshape(n, 1)
    L = cp.bmat([[A.T @ P + P @ A, off], [off.T, cp.reshape(-2 * t, (1, 1), order="C")]])
    prob = cp.Problem(cp.Minimize(t), [0.5 * (L + L.T) << 0])
    info: dict[str, Any] = {"problem": "margin"}
    if not _solve(prob, name, info, _TIGHT.get(name)) or P.value is None:
        return math.nan, info
    t_v, delta = margin_bound(A, B, C, P.value)
    info["t_solver"], info["t_verified"], info["P_shift"] = float(t.value), t_v, delta
    if not math.isfinite(t_v):
        info["note"] = "no shift of P makes A^T P + P A negative definite: no bound"
        return math.nan, info
    return -t_v, info


def _constraints(A: np.ndarray, B: np.ndarray, C: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """(V, W, u): P V = W exactly for the certificate; u = A^-1 B when Y(0) = 0, else None."""
    u = np.linalg.solve(A, B)
    zero_at_origin = abs(float(C @ u)) <= 1e-10 * np.linalg.norm(C) * np.linalg.norm(u)
    if zero_at_origin:
        return np.column_stack([B, u]), np.column_stack([C, -np.linalg.solve(A.T, C)]), u
    return B.reshape(-1, 1), C.reshape(-1, 1), None


def _certificate_lmi(A: np.ndarray, B: np.ndarray, C: np.ndarray, name: str) -> tuple[np.ndarray | None, dict]:
    """P (normalised) with P B = C^T (and P u = -A^-T C^T when Y(0) = 0), A^T P + P A < 0 off u."""
    import cvxpy as cp

    n = A.shape[0]
    info: dict[str, Any] = {"problem": "certificate"}
    if float(C @ B) <= 0:
        info["status"] = "infeasible by structure"
        info["note"] = (f"C B = {float(C @ B):.3g} <= 0: Y has relative degree > 1 or a negative "
                        "high-frequency gain, and no such Y is positive real")
        return None, info
    V, W, u = _constraints(A, B, C)
    Vp = np.linalg.pinv(V)
    P0 = W @ Vp + Vp.T @ W.T - Vp.T @ (V.T @ W) @ Vp      # symmetric, P0 V = W
    P0 = 0.5 * (P0 + P0.T)
    N = linalg.null_space(V.T)                              # P0 + N X N^T: every symmetric P with P V = W
    R = linalg.null_space(u.reshape(1, -1)) if u is not None else np.eye(n)
    X = cp.Variable((N.shape[1], N.shape[1]), symmetric=True)
    eps = cp.Variable()
    P = P0 + N @ X @ N.T
    Q = R.T @ (A.T @ P + P @ A) @ R
    bound = 1e6 * max(1.0, float(np.linalg.norm(P0, 2)))
    prob = cp.Problem(cp.Maximize(eps), [0.5 * (Q + Q.T) + eps * np.eye(R.shape[1]) << 0,
                                         0.5 * (P + P.T) >> 0, 0.5 * (P + P.T) << bound * np.eye(n),
                                         eps <= 1.0])
    if not _solve(prob, name, info) or X.value is None:
        return None, info
    info["eps"] = float(eps.value)
    Pv = P0 + N @ (0.5 * (X.value + X.value.T)) @ N.T
    return 0.5 * (Pv + Pv.T), info


def verify_certificate(A: np.ndarray, B: np.ndarray, C: np.ndarray, P: np.ndarray,
                       frequencies: np.ndarray) -> dict[str, Any]:
    """Check a positive-real certificate P of ``C (sI - A)^-1 B`` with NumPy alone."""
    n = A.shape[0]
    P = 0.5 * (P + P.T)
    out: dict[str, Any] = {}
    out["hurwitz"] = bool(np.linalg.eigvals(A).real.max() < 0)
    out["equality_residual"] = float(np.linalg.norm(P @ B - C) / np.linalg.norm(C))
    Q = A.T @ P + P @ A
    qn = float(np.linalg.norm(Q, 2))
    u = np.linalg.solve(A, B)
    zero_at_origin = abs(float(C @ u)) <= 1e-10 * np.linalg.norm(C) * np.linalg.norm(u)
    if zero_at_origin:
        out["origin_residual"] = float(np.linalg.norm(Q @ u) / (qn * np.linalg.norm(u)))
        R = linalg.null_space(u.reshape(1, -1))
    else:
        out["origin_residual"] = 0.0
        R = np.eye(n)
    lam = np.linalg.eigvalsh(R.T @ Q @ R)
    out["lyapunov_max_eigenvalue"] = float(lam[-1] / qn)
    out["P_min_eigenvalue"] = float(np.linalg.eigvalsh(P)[0] / np.linalg.norm(P, 2))
    w = np.asarray(frequencies, float)
    psi = np.linalg.solve(1j * w[:, None, None] * np.eye(n) - A,
                          np.broadcast_to(B.astype(complex)[:, None], (w.size, n, 1)))[:, :, 0]
    ReY = (psi @ C).real
    from_P = -0.5 * np.einsum("ki,ij,kj->k", psi.conj(), Q, psi).real
    out["identity_error"] = float(np.max(np.abs(ReY - from_P)) / max(np.abs(psi @ C).max(), 1e-300))
    out["passed"] = bool(out["hurwitz"] and out["equality_residual"] <= EQUALITY_TOLERANCE
                         and out["origin_residual"] <= EQUALITY_TOLERANCE
                         and out["lyapunov_max_eigenvalue"] <= -CERTIFICATE_MARGIN
                         and out["P_min_eigenvalue"] >= -1e-12 and out["identity_error"] <= 1e-6)
    return out


# --- the witness ------------------------------------------------------------------------------

def _witness(loop: ContactLoop, Y: LureSystem, w0: float, seed: int) -> PassivityWitness | None:
    y0 = complex(Y.frequency_response([w0])[0])
    if not y0.real < 0 or w0 <= 0:
        return None
    z0 = -1.0 / y0                                      # Z_e(j w0) that puts a pole at j w0
    b, X = z0.real, z0.imag

    def environment(damping: float) -> PassiveEnvironment:
        return (PassiveEnvironment(mass=X / w0, damping=damping) if X > 0
                else PassiveEnvironment(stiffness=-X * w0, damping=damping))

    # which way the poles +-j w0 cross as the damper changes: ds/db = -Y / (Y' Z + Y Z') at j w0
    s0 = 1j * w0
    n = Y.order
    psi = np.linalg.solve(s0 * np.eye(n) - Y.A, Y.B.astype(complex))
    dY = -complex(Y.C @ np.linalg.solve(s0 * np.eye(n) - Y.A, psi))
    dZ = X / w0 if X > 0 else X * w0 / s0 ** 2
    ds = -y0 / (dY * z0 + y0 * dZ)
    more, less = WITNESS_DAMPING
    chosen = None
    # the destabilising direction first; of its dampers the fastest growth (the shortest proof)
    for factors in ((more, less) if ds.real > 0 else (less, more)):
        for factor in factors:
            try:
                env = environment(factor * b)
                eig = np.linalg.eigvals(coupled_matrix(loop, env))
            except ParameterError:
                continue
            sigma = float(eig.real.max())
            if sigma > 1e-9 * max(1.0, float(np.abs(eig).max())) and (chosen is None or sigma > chosen[2]):
                chosen = env, eig, sigma
        if chosen is not None:
            break
    if chosen is None:
        return None
    env, eig, sigma = chosen
    duration = math.log(1e4) / sigma
    sim = simulate_coupled(loop, env, duration, seed=seed)
    confirmed = bool(sim["growth"] > 100.0 and abs(sim["rate"] - sigma) <= 0.1 * sigma)
    return PassivityWitness(env, float(w0), v.frozen(eig), sigma, sim["rate"], sim["growth"],
                            float(duration), confirmed)


def _unstable_witness(loop: ContactLoop, seed: int) -> PassivityWitness:
    """The loop is unstable in free space: the null environment destabilises it."""
    env = PassiveEnvironment()
    eig = np.linalg.eigvals(loop.M)
    sigma = float(eig.real.max())
    duration = math.log(1e4) / sigma if sigma > 0 else 10.0
    sim = simulate_coupled(loop, env, duration, seed=seed)
    confirmed = bool(sigma > 0 and sim["growth"] > 100.0 and abs(sim["rate"] - sigma) <= 0.1 * sigma)
    return PassivityWitness(env, 0.0, v.frozen(eig), sigma, sim["rate"], sim["growth"], float(duration),
                            confirmed)


def _without_axis_modes(Y: LureSystem, scale: float) -> LureSystem | None:
    """Y's realisation without the modes of A on the imaginary axis, when Y does not see them.

    An ordered Schur form puts them first (``[[T_a, T_12], [0, T_s]]``: unobservable
    when ``C Z`` vanishes on them) or last (uncontrollable when ``Z^T B`` does);
    None when Y sees them.
    """
    tol = MARGINAL_TOLERANCE * scale
    on_axis = lambda x: x.real >= -tol                          # noqa: E731
    stable = lambda x: x.real < -tol                            # noqa: E731
    for first, unobservable in ((on_axis, True), (stable, False)):
        T, Z, k = linalg.schur(Y.A, output="real", sort=first)
        Bz, Cz = Z.T @ Y.B, Y.C @ Z
        if unobservable:
            if np.linalg.norm(Cz[:k]) <= 1e-9 * np.linalg.norm(Cz):
                return LureSystem(T[k:, k:], Bz[k:], Cz[k:], name=Y.name)
        elif np.linalg.norm(Bz[k:]) <= 1e-9 * np.linalg.norm(Bz):
            return LureSystem(T[:k, :k], Bz[:k], Cz[:k], name=Y.name)
    return None


# --- the decision ------------------------------------------------------------------------------

def passivity(loop: ContactLoop, *, frequencies=None, solver: str = "CLARABEL", seed: int = 0) -> PassivityResult:
    """Is the loop's driving-point admittance positive real? The sweep, the KYP LMI and a witness.

    Parameters
    ----------
    loop : ContactLoop
        A continuous loop (:func:`~forcekit.analysis.impedance_contact_loop`,
        :func:`~forcekit.analysis.observer_contact_loop`).
    frequencies : array_like, optional
        The sweep's frequencies (rad/s); default a grid over the band of the
        poles and zeros (see :mod:`._passivity`).
    solver : str
        A CVXPY solver for semidefinite programmes.
    seed : int
        Seed of the witness' simulation (its initial state).

    Returns
    -------
    PassivityResult

    Raises
    ------
    ParameterError
        If ``loop`` is not a continuous ContactLoop, the frequencies are
        malformed or the solver is not an installed SDP solver.

    References
    ----------
    Colgate and Hogan 1988; Khalil 2002, Lemmas 6.2-6.3; Boyd et al. 1994, sec. 2.7.2.
    """
    from ._popov_margins import check_solver

    loop = _continuous(loop, "passivity")
    name = check_solver(solver)
    t0 = time.perf_counter()
    Y = driving_point_admittance(loop)
    desc = loop.description
    eig = np.linalg.eigvals(loop.M)
    scale = max(1.0, float(np.abs(eig).max()))
    top = float(eig.real.max())
    hurwitz = top < -MARGINAL_TOLERANCE * scale
    if top > MARGINAL_TOLERANCE * scale:
        witness = _unstable_witness(loop, seed)
        return PassivityResult(False, True, False, math.nan, math.nan, math.nan, None, {}, witness,
                               f"the loop in free space is unstable (max Re eig(M) = {witness.growth_rate:.4g} "
                               "1/s): no environment at all keeps it stable", desc,
                               solve_seconds=time.perf_counter() - t0)
    if not np.any(loop.force_input):
        return PassivityResult(hurwitz, True, hurwitz, 0.0, 0.0, 0.0, None, {"trivial": "f = 0, Y = 0"}, None,
                               "the contact force enters nothing (f = 0): Y = 0, the environment cannot act on "
                               "the loop" + ("" if hurwitz else ", but M has eigenvalues on the imaginary axis"),
                               desc, solve_seconds=time.perf_counter() - t0)
    note = ""
    if not hurwitz:
        Y = _without_axis_modes(Y, scale)
        if Y is None:
            return PassivityResult(False, False, False, math.nan, math.nan, math.nan, None, {}, None,
                                   "M has eigenvalues on the imaginary axis that Y sees (a pole of Y on the "
                                   "axis): not certified (the sweep and the LMI need a Hurwitz realisation)",
                                   desc, solve_seconds=time.perf_counter() - t0)
        note = ("; M has eigenvalues on the imaginary axis (max Re eig(M) = "
                f"{top:.3g}), unseen by Y (removed): the loop drifts in free space, so it is not passive")
    margin, w_min, peak, count = _sweep(Y, frequencies)
    sweep_passive = margin >= -SWEEP_TOLERANCE * peak
    A, B, C, w0, alpha, back = _normalised(Y)
    lmi_margin_n, margin_info = _margin_lmi(A, B, C, name)
    lmi_margin = lmi_margin_n * alpha
    solver_info: dict[str, Any] = {"name": name, "margin": margin_info}
    certificate, verification = None, {}
    # the certificate LMI can only succeed when the margin LMI leaves no room for a violation
    if sweep_passive or not (lmi_margin_n < -1e-6):
        P_n, cert_info = _certificate_lmi(A, B, C, name)
        solver_info["certificate"] = cert_info
        if P_n is not None:
            wv = _grid(Y, n=200, per_resonance=11) / w0
            verification = verify_certificate(A, B, C, P_n, wv)
            if verification["passed"]:
                certificate = v.frozen(back @ P_n @ back)
    lmi_passive = certificate is not None
    if sweep_passive:
        agree = lmi_passive
    else:
        agree = (not lmi_passive and math.isfinite(lmi_margin)
                 and abs(lmi_margin - margin) <= AGREEMENT_RTOL * abs(margin))
    passive = bool(hurwitz and sweep_passive and lmi_passive)
    witness = None if passive or sweep_passive else _witness(loop, Y, w_min, seed)
    if passive:
        reason = (f"Re Y(jw) >= 0 on the sweep (min {margin:.4g} at {w_min:.4g} rad/s) and the "
                  "positive-real LMI's storage x^T P x / 2 is verified: stable against every passive "
                  "environment")
    elif sweep_passive:
        note = (solver_info.get("certificate", {}).get("note") or
                ("the certificate failed its verification" if verification else
                 f"the positive-real LMI has no solution (solver status "
                 f"{solver_info.get('certificate', {}).get('status')!r})"))
        reason = (f"the sweep finds Re Y(jw) >= 0 (min {margin:.4g} at {w_min:.4g} rad/s) but {note}: "
                  "not certified")
    else:
        reason = (f"Re Y(jw) = {margin:.4g} rad/(N s) < 0 at w = {w_min:.4g} rad/s: the loop gives energy "
                  f"to the environment there; the LMI bounds min Re Y below by {lmi_margin:.4g}")
        if witness is not None:
            reason += (f"; witness: {witness.environment.describe()} destabilises it "
                       f"(growth rate {witness.growth_rate:.4g} 1/s"
                       f"{', confirmed by simulation' if witness.confirmed else ', NOT confirmed by simulation'})")
        if not agree:
            reason += "; the sweep and the LMI disagree on the margin"
    reason += note
    return PassivityResult(passive, bool(agree), hurwitz, margin, w_min, lmi_margin, certificate,
                           verification, witness, reason, desc, count, solver_info,
                           time.perf_counter() - t0)
