"""Certificates of the sampled loop: the contact loop as it runs, sample to sample.

The implemented loop is discrete: the plant (4.7) under a zero-order hold over
one period Ts (exact, by the matrix exponential), the law's own discrete
linear part (:meth:`~forcekit.control.Controller.to_statespace`: inputs the
measured position, the measured force, the reference, and the motor velocity
for ``velocity='true'``; output the torque), and the contact force measured at
the samples.  When the contact force does not act on the plant (lever arm 0,
the thesis' analysis model (5.8)-(5.9), ``ContactSpring.measuring_only``), the
map from one sample to the next is exactly the discrete piecewise affine system

    z+ = M z + m + f F_k,     F_k = k max(0, z_p - xc)  (+ c z_v while z_p > xc)

in z = [plant state; law state]: a :class:`ContactLoop` with ``sampling_period
= Ts`` (:func:`sampled_contact_loop`).  Saturations (torque, position-reference
limits) are left out, as in the law's linear part: a certificate holds while
nothing saturates.  With a lever arm > 0 the force acts on the arm between
the samples and the contact switches inside a period, so the sampled map is not
piecewise affine in the sample states: :func:`certify_sampled_law` then
answers 'not certified' with that reason.

:func:`certify_sampled` searches a (piecewise) quadratic Lyapunov function of
the discrete PWA system (Ferrari-Trecate et al. 2002; Mignone et al. 2000):
``V_i(x) = x^T P_i x`` on a cell holding the equilibrium, ``[x;1]^T P_i [x;1]``
on the others, with ``V_j(A_i x + a_i) < V_i(x)`` for every pair of cells
(i, j), by the S-procedure on x in cell i and its successor in cell j.  Each
condition is written by a Schur complement,

    [[P_i - S_ij,  A_i^T P_j],
     [P_j A_i,     P_j     ]]  > 0,

which is affine in the cell data (A_i, a_i) for fixed P and multipliers (the
multipliers pair each successor row with a row of the current cell or the
constant 1, never with itself, so the S-term is affine too).  The normalised
contact loop (:meth:`ContactLoop.normalized`) has a partition that does not
depend on (k, c) and cells affine in them, so the conditions imposed at the
corners of a (k, c) box with the same P and multipliers hold on the box.  The
cells may be discontinuous in V: a discrete-time map needs no continuity.

The verification is independent of the solver: from the returned matrices
alone it recomputes every LMI at the corners and at points sampled inside the
box (eigenvalues, multipliers clipped at zero), and iterates the loop itself
(in its original coordinates) from random states at those (k, c), checking that
V decreases at every sample.  Only then is the status 'certified'.

References
----------
G. Ferrari-Trecate, F. A. Cuzzola, D. Mignone and M. Morari, "Analysis of
discrete-time piecewise affine and hybrid systems", Automatica 38(12), 2002
(piecewise quadratic Lyapunov functions of discrete PWA systems by LMIs, over
the possible transitions, with the S-procedure).
D. Mignone, G. Ferrari-Trecate and M. Morari, "Stability and stabilization of
piecewise affine and hybrid systems: an LMI approach", Proc. 39th IEEE CDC,
2000.
S. Boyd, L. El Ghaoui, E. Feron and V. Balakrishnan, *Linear Matrix
Inequalities in System and Control Theory*, SIAM 1994, secs. 2.1 and 5.1
(Schur complements; polytopic systems).
K. J. Astrom and B. Wittenmark, *Computer-Controlled Systems*, 3rd ed., 1997,
ch. 2 (zero-order-hold sampling).  Henriksson 2000, eqs. (4.7), (5.8)-(5.9),
(6.3), (6.8).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy import linalg

from .._core import validate as v
from .._core.errors import ParameterError
from ._contact_loop import ContactLoop, _interval
from ._pwa import PiecewiseAffineSystem

__all__ = ["SampledCertificate", "SampledVerification", "SampledKLimit", "sampled_contact_loop",
           "certify_sampled", "certify_sampled_law", "sampled_k_limit", "spectral_radius_limit",
           "NOT_PIECEWISE_AFFINE"]

STATUSES = ("certified", "not certified", "numerical trouble")
METHODS = ("piecewise", "quadratic")
FALLBACK_SOLVER = "SCS"
#: Relative margin the LMIs' eigenvalues must clear (times the LMI's 2-norm).
LMI_TOLERANCE = 1e-9
#: An optimal LMI margin t at or below this is no strictly feasible point (the LMIs are
#: normalised by P <= I, so t is on the scale of the LMIs' entries).
MARGIN_FLOOR = 1e-7
#: Why a loop whose contact force acts on the arm has no sampled PWA certificate.
NOT_PIECEWISE_AFFINE = (
    "the contact force acts on the arm (lever arm > 0), so the contact switches between the "
    "samples and the sample-to-sample map is not piecewise affine in the sample states; no "
    "sampled-data method for it is implemented")


# --- the sampled loop -------------------------------------------------------------------

def _zoh(A: np.ndarray, B: np.ndarray, Ts: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact zero-order-hold sampling: expm([[A, B], [0, 0]] Ts) (Astrom & Wittenmark, ch. 2)."""
    n = A.shape[0]
    aug = np.zeros((n + 1, n + 1))
    aug[:n, :n], aug[:n, n] = A, B
    E = linalg.expm(aug * Ts)
    return E[:n, :n], E[:n, n]


def sampled_contact_loop(law: Any, model: Any, *, surface: float, reference: float,
                         lever_arm: float = 0.0) -> ContactLoop:
    """The implemented loop from sample to sample as a discrete :class:`ContactLoop`.

    Parameters
    ----------
    law : Controller
        A built-in law (any object with ``Ts`` and ``to_statespace()``); its
        linear part is used, saturations left out.
    model : TwoMassJoint
        The plant (A 4x4, B; states phi1, w1, phi2, w2), held over Ts.
    surface : float
        Surface position xc (rad).
    reference : float
        The law's constant reference (rad, or N for a force law).
    lever_arm : float
        Must be 0 (the thesis' analysis model: the force is measured, the plant
        does not feel it).

    Returns
    -------
    ContactLoop
        States ``[phi1, w1, phi2, w2, law states...]`` with ``sampling_period =
        law.Ts``; ``z+ = M z + m + f F`` with F the force measured at the sample.

    Raises
    ------
    ParameterError
        A lever arm > 0 (:data:`NOT_PIECEWISE_AFFINE`), a law without a linear
        part, or a model that is not a two-mass joint.
    """
    from ._impedance_pwa import _plant

    A, b = _plant(model)
    xc, r = v.real("surface", surface), v.real("reference", reference)
    if v.nonnegative("lever_arm", lever_arm) > 0:
        raise ParameterError(f"lever_arm = {lever_arm:g}: {NOT_PIECEWISE_AFFINE}")
    if not hasattr(law, "to_statespace"):
        raise ParameterError(f"law = {type(law).__name__}: expected a law with to_statespace() "
                             "(a built-in forcekit.control law)")
    (Ad, Bd, Cd, Dd, Ts, inputs, state_names), _ = _law_part(law)
    Phi, Gam = _zoh(A, b, Ts)
    ns = Ad.shape[0] if Ad.size else 0
    n = 4 + ns
    # which plant state each input reads (None: the force or the reference)
    plant_input = {"position_measured": 0, "motor_velocity": 1}
    Kx = np.zeros((len(inputs), 4))      # inputs read from the plant state
    for i, name in enumerate(inputs):
        if name in plant_input:
            Kx[i, plant_input[name]] = 1.0
        elif name not in ("force_measured", "reference"):
            raise ParameterError(f"{type(law).__name__}: input {name!r} of its linear part is not "
                                 "one the sampled loop knows")
    iF, iR = inputs.index("force_measured"), inputs.index("reference")
    D = Dd.reshape(-1)
    M = np.zeros((n, n))
    M[:4, :4] = Phi + np.outer(Gam, D @ Kx)
    m = np.zeros(n)
    f = np.zeros(n)
    m[:4], f[:4] = Gam * D[iR] * r, Gam * D[iF]
    if ns:
        M[:4, 4:] = np.outer(Gam, Cd.reshape(-1))
        M[4:, :4] = Bd @ Kx
        M[4:, 4:] = Ad
        m[4:], f[4:] = Bd[:, iR] * r, Bd[:, iF]
    names = ("phi1", "w1", "phi2", "w2") + state_names
    desc = (f"{type(law).__name__} sampled at Ts = {Ts:g} s (ZOH plant, the law's linear part), "
            f"xc = {xc:g}, reference {r:g}, force measured at the samples (lever arm 0)")
    return ContactLoop(M, m, f, position=2, velocity=3, surface=xc, state_names=names,
                       description=desc, sampling_period=Ts)


def _law_part(law: Any):
    """The law's linear part without its frozen states (x+ = x, no input: e.g. the
    integral of a P law), which hold their initial value 0 and only add a constant 0."""
    ss = law.to_statespace()
    Ad, Bd, Cd, Dd = (np.atleast_2d(np.asarray(x, float)) for x in (ss.A, ss.B, ss.C, ss.D))
    ns = ss.nstates
    Ad, Bd, Cd = Ad.reshape(ns, ns), Bd.reshape(ns, -1), Cd.reshape(1, ns)
    frozen = [j for j in range(ns) if np.array_equal(Ad[j], np.eye(ns)[j]) and not np.any(Bd[j])
              and not np.any(np.delete(Ad[:, j], j))]
    keep = [j for j in range(ns) if j not in frozen]
    names = tuple(ss.state_labels[j] for j in keep)
    return (Ad[np.ix_(keep, keep)], Bd[keep], Cd[:, keep], Dd, float(ss.dt), list(ss.input_labels),
            names), keep


def initial_loop_state(law: Any, loop: ContactLoop, x0: Any = None, reference: float = 0.0) -> np.ndarray:
    """z0 = [x0; the law's linear state after ``initial_state(x0[0], reference)``] (as simulate starts)."""
    x = np.zeros(4) if x0 is None else np.asarray(x0, float).reshape(4)
    full = law.linear_state(law.initial_state(float(x[0]), float(reference)))
    keep = _law_part(law)[1]
    if np.any(np.delete(full, keep)):
        raise ParameterError(f"{type(law).__name__}: a frozen state of its linear part starts nonzero")
    s = full[keep]
    z = np.concatenate([x, s])
    if z.shape != (loop.n,):
        raise ParameterError(f"the law's linear state has {s.size} entries: expected {loop.n - 4}")
    return z


def iterate_loop(loop: ContactLoop, z0: Any, steps: int, k: float, c: float = 0.0) -> np.ndarray:
    """The samples z_0 .. z_steps of ``z+ = M z + m + f F(z)`` (F as the loop's contact)."""
    z = np.array(z0, float).reshape(loop.n)
    out = np.empty((steps + 1, loop.n))
    out[0] = z
    for t in range(steps):
        pen = z[loop.position] - loop.surface
        F = k * pen + c * z[loop.velocity] if pen > 0 else 0.0
        z = loop.M @ z + loop.m + loop.force_input * F
        out[t + 1] = z
    return out


# --- results ----------------------------------------------------------------------------

@dataclass(frozen=True, eq=False)
class SampledVerification:
    """The independent check of a sampled certificate.

    Attributes
    ----------
    passed : bool
        Every check below passed.
    lmi : dict
        Per LMI (``"k=.., c=..: cell i -> j"``): ``{"min_eigenvalue", "threshold", "passed"}``,
        at the corners and at the points sampled inside the box.
    points : tuple of (k, c)
        Where the LMIs and the trajectories were checked.
    multipliers_nonnegative : bool
        The S-procedure multipliers are >= 0 (they are clipped at 0 before the check).
    max_relative_increase : float
        Largest ``(V(z+) - V(z)) / V(z)`` over the sampled trajectories (< 0 to pass).
    trajectories, steps : int
        How many trajectories, and samples in all.
    tolerance : float
        Relative LMI margin used.
    """

    passed: bool
    lmi: dict
    points: tuple
    multipliers_nonnegative: bool
    max_relative_increase: float
    trajectories: int
    steps: int
    tolerance: float = LMI_TOLERANCE

    def to_dict(self) -> dict:
        return {"passed": self.passed, "lmi": self.lmi, "points": [list(p) for p in self.points],
                "multipliers_nonnegative": self.multipliers_nonnegative,
                "max_relative_increase": self.max_relative_increase,
                "trajectories": self.trajectories, "steps": self.steps, "tolerance": self.tolerance}


@dataclass(frozen=True, eq=False)
class SampledCertificate:
    """A (possibly failed) search for a Lyapunov function of the sampled loop.

    Attributes
    ----------
    status : {'certified', 'not certified', 'numerical trouble'}
    method : {'piecewise', 'quadratic'}
    loop : ContactLoop or None
        The discrete loop (None when a PWA system was given).
    system : PiecewiseAffineSystem or None
        The normalised system at the first corner (or the system given).
    k_range, c_range : tuple of float
        The box of contact stiffness (N/rad) and damping (N s/rad) covered.
    corners : tuple of (k, c)
        The corners of the box (one for a single k; ``(nan, nan)`` for a PWA system).
    P : tuple of ndarray
        Per cell, in the system's (normalised) coordinates: n x n (``V = x^T P x``)
        for the cell with the equilibrium, (n+1) x (n+1) (``V = [x;1]^T P [x;1]``)
        for the others; one V for the whole box.  Empty if nothing was found.
    multipliers : dict
        The S-procedure multipliers per transition (``"i->j"``), >= 0.
    verification : SampledVerification or None
    spectral_radius : float
        Largest spectral radius of the equilibrium's cell over the corners (< 1 needed).
    solver : dict
        ``name``, ``status``, ``margin`` (the LMIs' optimal t) and ``attempts``.
    solve_seconds : float
    reason : str
        Why the status is what it is.
    notes : tuple of str
    scaling : ndarray or None
        The diagonal state scaling of the LMIs (powers of two).
    """

    status: str
    method: str
    loop: ContactLoop | None
    system: PiecewiseAffineSystem | None
    k_range: tuple[float, float] | None = None
    c_range: tuple[float, float] = (0.0, 0.0)
    corners: tuple = ()
    P: tuple = ()
    multipliers: dict = field(default_factory=dict)
    verification: SampledVerification | None = None
    spectral_radius: float = math.nan
    solver: dict = field(default_factory=dict)
    solve_seconds: float = 0.0
    reason: str = ""
    notes: tuple[str, ...] = ()
    scaling: np.ndarray | None = None

    @property
    def certified(self) -> bool:
        """True if a verified Lyapunov function of the sampled loop was found."""
        return self.status == "certified"

    def value(self, xi: Any) -> np.ndarray:
        """V at the rows of ``xi`` (N, n), normalised coordinates; nan without P."""
        X = np.atleast_2d(np.asarray(xi, float))
        if not self.P or self.system is None:
            out = np.full(X.shape[0], np.nan)
        else:
            out = _value(self.P, _cells_geometry(self.system), X)
        return out if np.ndim(xi) > 1 else out[0]

    def value_at(self, z: Any, k: float, c: float = 0.0) -> np.ndarray:
        """V((z - z*(k, c)) / |d(k, c)|) at loop states z (rows): the certificate's V."""
        if self.loop is None:
            raise ParameterError("value_at: this certificate was made for a PWA system, not a loop")
        Z = np.atleast_2d(np.asarray(z, float))
        xi = (Z - self.loop.equilibrium(k, c)) / abs(self.loop.distance(k, c))
        out = self.value(xi)
        return out if np.ndim(z) > 1 else out[0]

    def to_dict(self) -> dict:
        """JSON-friendly mapping (matrices as nested lists)."""
        return {"status": self.status, "method": self.method,
                "k_range": None if self.k_range is None else list(self.k_range),
                "c_range": list(self.c_range), "corners": [list(kc) for kc in self.corners],
                "P": [p.tolist() for p in self.P],
                "multipliers": {key: list(map(float, u)) for key, u in self.multipliers.items()},
                "verification": None if self.verification is None else self.verification.to_dict(),
                "spectral_radius": self.spectral_radius, "solver": self.solver,
                "solve_seconds": self.solve_seconds, "reason": self.reason, "notes": list(self.notes),
                "sampling_period": None if self.loop is None else self.loop.sampling_period}


# --- the LMIs ---------------------------------------------------------------------------

def _cells_geometry(system: PiecewiseAffineSystem) -> list[tuple[np.ndarray, np.ndarray, bool]]:
    """(G, g, holds the equilibrium) per cell."""
    return [(np.asarray(c.G, float), np.asarray(c.g, float), bool(c.contains_origin)) for c in system.cells]


def _value(P: tuple, geometry: list, X: np.ndarray) -> np.ndarray:
    """V per row of X: the first cell whose rows hold (exactly), else the closest one."""
    res = np.stack([np.min(X @ G.T + g, axis=1) if G.size else np.full(X.shape[0], np.inf)
                    for G, g, _ in geometry], axis=1)
    inside = res >= 0
    idx = np.where(inside.any(axis=1), np.argmax(inside, axis=1), np.argmax(res, axis=1))
    out = np.empty(X.shape[0])
    for i, Pi in enumerate(P):
        sel = idx == i
        if np.any(sel):
            Xb = X[sel] if Pi.shape[0] == X.shape[1] else np.hstack([X[sel], np.ones((sel.sum(), 1))])
            out[sel] = np.einsum("ij,jk,ik->i", Xb, Pi, Xb)
    return out


def _transitions(method: str, geometry: list) -> list[tuple[int, int]]:
    """The conditions: every pair (i, j) for 'piecewise'; one per cell for 'quadratic' (j = i)."""
    p = len(geometry)
    if method == "quadratic":
        return [(i, i) for i in range(p)]
    return [(i, j) for i in range(p) for j in range(p)]


def _rows(geometry: list, cell_data: list, i: int, j: int, method: str, S: np.ndarray) -> list[tuple[np.ndarray, bool]]:
    """The S-procedure rows in scaled extended coordinates [w; 1]: (row, is a successor row).

    Rows of cell i ``[G_i S, g_i]``, the constant 1, and (piecewise method) the
    rows of cell j applied to the successor, ``[G_j A_i S, G_j a_i + g_j]``.
    """
    n = S.size
    G, g, _ = geometry[i]
    rows = [(np.append(G[r] * S, g[r]), False) for r in range(G.shape[0])]
    const = np.zeros(n + 1)
    const[n] = 1.0
    rows.append((const, False))
    if method == "piecewise":
        A, a = cell_data[i]
        Gj, gj, _ = geometry[j]
        for r in range(Gj.shape[0]):
            rows.append((np.append((Gj[r] @ A) * S, Gj[r] @ a + gj[r]), True))
    return rows


def _pairs(rows: list) -> list[tuple[int, int]]:
    """Multiplier pairs: two distinct rows, not both successor rows (keeps the S-term affine)."""
    return [(p, q) for p in range(len(rows)) for q in range(p + 1, len(rows))
            if not (rows[p][1] and rows[q][1])]


def _lmi_blocks(geometry, cell_data, i, j, method, S):
    """The constant parts of LMI (i, j) in scaled coordinates: (kind, Ai_w, ai_w, rows, pairs).

    kind 'homogeneous': both cells hold the equilibrium (x in R^n, no S-procedure);
    'extended': x_bar = [w; 1] with the S-procedure.
    """
    A, a = cell_data[i]
    Aw = A * S[None, :] / S[:, None]        # S^-1 A S
    aw = a / S
    origin_i, origin_j = geometry[i][2], geometry[j][2]
    if method == "quadratic":
        origin_j = True                      # one V = x^T P x everywhere
    if origin_i and origin_j:
        return "homogeneous", Aw, aw, [], []
    rows = _rows(geometry, cell_data, i, j, method, S)
    return "extended", Aw, aw, rows, _pairs(rows)


def _assemble(kind, Aw, aw, rows, pairs, Pi, Pj, u, Ts, bmat, zeros):
    """The decrease condition V_j(y) < V_i(x) - S (y the successor) as one LMI, in delta form.

    With y = E x + Ts D x (D = (A - I)/Ts and a/Ts, the delta operator) the condition
    ``X_i - S - (E + Ts D)^T P_j (E + Ts D) > 0``, divided by Ts and written by a
    Schur complement, is

        [[(X_i - S - E^T P_j E)/Ts - D^T P_j E - E^T P_j D,  D^T P_j],
         [P_j D,                                             P_j/Ts ]]  > 0,

    affine in D for fixed P and multipliers; the same inequality as the shift form
    ``[[X_i - S, A^T P_j], [P_j A, P_j]] > 0``, without its difference of nearly equal
    terms when Ts is short against the loop's time constants (Middleton and Goodwin 1990).
    """
    n = Aw.shape[0]
    delta = (Aw - np.eye(n)) / Ts
    if kind == "homogeneous":
        X, E, D = Pi, np.eye(n), delta
    else:
        # an n x n P is V = x^T P x (the equilibrium's cell, or the quadratic method's one V)
        X = bmat([[Pi, zeros((n, 1))], [zeros((1, n)), zeros((1, 1))]]) if Pi.shape[0] == n else Pi
        for (p, q), up in zip(pairs, u):
            rp, rq = rows[p][0], rows[q][0]
            X = X - up * (np.outer(rp, rq) + np.outer(rq, rp))
        Dn = np.hstack([delta, (aw / Ts)[:, None]])
        if Pj.shape[0] == n:
            E, D = np.eye(n, n + 1), Dn
        else:
            E, D = np.eye(n + 1), np.vstack([Dn, np.zeros((1, n + 1))])
    top = (X - E.T @ Pj @ E) / Ts - D.T @ Pj @ E - E.T @ Pj @ D
    return bmat([[top, D.T @ Pj], [Pj @ D, Pj / Ts]])


def _scaling(A: np.ndarray) -> np.ndarray:
    """Diagonal scaling (powers of two) from the discrete Lyapunov solution X = A X A^T + I."""
    try:
        X = linalg.solve_discrete_lyapunov(A, np.eye(A.shape[0]))
        d = np.sqrt(np.clip(np.diag(X), 1e-300, None))
    except (linalg.LinAlgError, ValueError):
        d = np.ones(A.shape[0])
    if not np.all(np.isfinite(d)) or np.any(d <= 0):
        d = np.ones(A.shape[0])
    d = d / np.exp(np.mean(np.log(d)))
    return 2.0 ** np.round(np.log2(d))


def _solve(geometry, corners_data, method, S, Ts, solver):
    """Maximise t with every LMI >= t I at every corner with the same P and multipliers,
    P <= I (scaled).  Returns ((P, u, t), info) or (None, info)."""
    import cvxpy as cp

    n = S.size
    p = len(geometry)
    if method == "quadratic":
        Pq = cp.Variable((n, n), symmetric=True)
        P = [Pq] * p
    else:
        P = [cp.Variable((n, n) if geometry[i][2] else (n + 1, n + 1), symmetric=True) for i in range(p)]
    t = cp.Variable()
    cons = [t <= 1.0] + [Pv << np.eye(Pv.shape[0]) for Pv in {id(x): x for x in P}.values()]
    u = {}
    for i, j in _transitions(method, geometry):
        npairs = len(_lmi_blocks(geometry, corners_data[0], i, j, method, S)[4])
        u[(i, j)] = cp.Variable(npairs, nonneg=True) if npairs else None
        for data in corners_data:
            kind, Aw, aw, rows, pairs = _lmi_blocks(geometry, data, i, j, method, S)
            uu = [u[(i, j)][q] for q in range(npairs)] if npairs else []
            L = _assemble(kind, Aw, aw, rows, pairs, P[i], P[j], uu, Ts, cp.bmat, np.zeros)
            L = (L + L.T) / 2
            cons.append(L >> t * np.eye(L.shape[0]))
    prob = cp.Problem(cp.Maximize(t), cons)
    try:
        prob.solve(solver=solver)
    except (cp.error.SolverError, ArithmeticError, ValueError) as exc:
        return None, {"name": solver, "status": f"error: {exc}"}
    info = {"name": solver, "status": prob.status, "margin": None if t.value is None else float(t.value)}
    if t.value is None or any(Pv.value is None for Pv in P):
        return None, info
    Pn = tuple(np.array(Pv.value, float) for Pv in P)
    un = {key: (np.zeros(0) if val is None else np.maximum(np.array(val.value, float).reshape(-1), 0.0))
          for key, val in u.items()}
    return (Pn, un, float(t.value)), info


def _origin_cell_feasible(corners_data, origin: int, S, Ts, solver) -> bool:
    """The necessary part alone: one P with the equilibrium's cell decreasing at every corner.

    Both methods impose this LMI (cell i -> i, homogeneous) with the same P at the
    corners, so when it has no strictly feasible point nothing else is solved.
    """
    import cvxpy as cp

    n = S.size
    P = cp.Variable((n, n), symmetric=True)
    t = cp.Variable()
    cons = [t <= 1.0, P << np.eye(n)]
    for data in corners_data:
        A = data[origin][0]
        Aw = A * S[None, :] / S[:, None]
        L = _assemble("homogeneous", Aw, np.zeros(n), [], [], P, P, [], Ts, cp.bmat, np.zeros)
        cons.append((L + L.T) / 2 >> t * np.eye(2 * n))
    prob = cp.Problem(cp.Maximize(t), cons)
    try:
        prob.solve(solver=solver)
    except (cp.error.SolverError, ArithmeticError, ValueError):
        return True                     # undecided: let the full search answer
    if prob.status in ("infeasible", "infeasible_inaccurate"):
        return False
    return not (prob.status == "optimal" and t.value is not None and t.value <= MARGIN_FLOOR)


def _unscale(P: tuple, S: np.ndarray) -> tuple:
    """P in the system's coordinates: V = w^T P_w w with w = S^-1 x (extended: [S^-1 x; 1])."""
    out = []
    for Pw in P:
        s = 1.0 / S if Pw.shape[0] == S.size else np.append(1.0 / S, 1.0)
        out.append(Pw * s[:, None] * s[None, :])
    return tuple(out)


def _check_lmis(geometry, data, method, S, P, u, Ts, label, tol):
    """The LMIs at one point, recomputed with NumPy: {name: {...}} and all passed."""
    out, ok = {}, True
    for i, j in _transitions(method, geometry):
        kind, Aw, aw, rows, pairs = _lmi_blocks(geometry, data, i, j, method, S)
        uu = list(np.maximum(u.get((i, j), np.zeros(0)), 0.0))
        if len(uu) != len(pairs):
            return {f"{label}: cell {i + 1} -> {j + 1}": {"passed": False}}, False
        L = _assemble(kind, Aw, aw, rows, pairs, P[i], P[j], uu, Ts, np.block, np.zeros)
        L = (L + L.T) / 2
        lam = float(np.linalg.eigvalsh(L).min())
        thr = tol * float(np.linalg.norm(L, 2))
        passed = bool(np.isfinite(lam) and lam > thr)
        ok &= passed
        out[f"{label}: cell {i + 1} -> {j + 1}"] = {"min_eigenvalue": lam, "threshold": thr, "passed": passed}
    return out, ok


def _cell_data(system: PiecewiseAffineSystem) -> list[tuple[np.ndarray, np.ndarray]]:
    return [(np.asarray(c.A, float), np.asarray(c.a, float)) for c in system.cells]


def _same_partition(systems: list[PiecewiseAffineSystem]) -> bool:
    g0 = _cells_geometry(systems[0])
    for s in systems[1:]:
        g = _cells_geometry(s)
        if len(g) != len(g0) or any(a[2] != b[2] or a[0].shape != b[0].shape
                                    or not np.allclose(a[0], b[0], rtol=1e-12, atol=1e-12)
                                    or not np.allclose(a[1], b[1], rtol=1e-12, atol=1e-12)
                                    for a, b in zip(g0, g)):
            return False
    return True


def _spectral_radius(A: np.ndarray) -> float:
    return float(np.max(np.abs(np.linalg.eigvals(A))))


# --- the search --------------------------------------------------------------------------

def certify_sampled(loop_or_system: ContactLoop | PiecewiseAffineSystem, *, k: float | None = None,
                    k_range: tuple[float, float] | None = None,
                    damping_range: tuple[float, float] = (0.0, 0.0), method: str = "piecewise",
                    solver: str = "CLARABEL", interior_samples: int = 3, trajectories: int = 12,
                    trajectory_steps: int = 300, seed: int = 0,
                    sampling_period: float | None = None, fallback: bool = True) -> SampledCertificate:
    """Search and verify a (piecewise) quadratic Lyapunov function of the sampled loop.

    Parameters
    ----------
    loop_or_system : ContactLoop or PiecewiseAffineSystem
        A discrete contact loop (``sampling_period`` set; :func:`sampled_contact_loop`),
        or a discrete PWA system ``x+ = A_i x + a_i`` with its equilibrium at
        the origin (certified as given; ``k``/``k_range`` not used).
    k : float, optional
        One contact stiffness (N/rad); or
    k_range : (kmin, kmax), optional
        A box of stiffness: the certificate covers every k in it.
    damping_range : (cmin, cmax)
        Contact damping (N s/rad) covered; with k this must be one value (cmin = cmax).
    method : {'piecewise', 'quadratic'}
        One V per cell (Ferrari-Trecate et al. 2002), or one V for all cells.
    solver : str
        CVXPY solver; SCS is tried when it fails or its matrices do not verify.
    interior_samples : int
        Points (k, c) drawn inside the box (besides the corners and the centre)
        where the verification recomputes the LMIs and iterates the loop.
    trajectories, trajectory_steps : int
        Random trajectories per checked point, and their length in samples.
    seed : int
        Seed of the verification's sampling.
    sampling_period : float, optional
        For a PWA system: its period (s), which conditions the delta-form LMIs
        (default 1; a loop's own ``sampling_period`` is used for a loop).
    fallback : bool
        Try SCS when the solver fails (False: a failure is 'numerical trouble').

    Returns
    -------
    SampledCertificate
        'certified' only if the independent verification passed.

    Raises
    ------
    ParameterError
        A continuous loop, both or neither of k and k_range for a loop, a bad
        range or method, a solver that is not installed.

    References
    ----------
    Ferrari-Trecate, Cuzzola, Mignone and Morari, Automatica 38(12), 2002;
    Mignone, Ferrari-Trecate and Morari, CDC 2000; Boyd et al. 1994, sec. 5.1.
    """
    import cvxpy as cp

    if method not in METHODS:
        raise ParameterError(f"method = {method!r}: expected one of {METHODS}")
    installed = cp.installed_solvers()
    if solver not in installed:
        raise ParameterError(f"solver = {solver!r}: not installed (installed: {', '.join(installed)})")
    for name, val in (("interior_samples", interior_samples), ("trajectories", trajectories),
                      ("trajectory_steps", trajectory_steps)):
        if isinstance(val, bool) or not isinstance(val, (int, np.integer)) or val < 0:
            raise ParameterError(f"{name} = {val!r}: expected an integer >= 0")
    t0 = time.perf_counter()
    rng = np.random.default_rng(seed)
    loop = None
    if isinstance(loop_or_system, ContactLoop):
        loop = loop_or_system
        if not loop.discrete:
            raise ParameterError("loop: a continuous ContactLoop (sampling_period None): expected the "
                                 "sampled loop (sampled_contact_loop)")
        if (k is None) == (k_range is None):
            raise ParameterError(f"k = {k!r}, k_range = {k_range!r}: expected exactly one of them")
        kr = (v.positive("k", k),) * 2 if k is not None else _interval("k_range", k_range, positive=True)
        cr = _interval("damping_range", damping_range, positive=False)
        corners = loop.vertices(kr, cr)
        centre = ((kr[0] + kr[1]) / 2, (cr[0] + cr[1]) / 2)
        inner = [centre] + [(float(rng.uniform(*kr)), float(rng.uniform(*cr))) for _ in range(interior_samples)]
        inner = [p for p in dict.fromkeys(inner) if p not in corners]
        systems = [loop.normalized(kk, cc) for kk, cc in corners]
    elif isinstance(loop_or_system, PiecewiseAffineSystem):
        if k is not None or k_range is not None:
            raise ParameterError("k/k_range: not used with a PWA system (it is certified as given)")
        kr, cr = None, (0.0, 0.0)
        corners, inner = [(math.nan, math.nan)], []
        systems = [loop_or_system]
    else:
        raise ParameterError(f"loop_or_system = {type(loop_or_system).__name__}: expected a discrete "
                             "ContactLoop or a PiecewiseAffineSystem")
    system = systems[0]
    Ts = loop.sampling_period if loop is not None else (
        1.0 if sampling_period is None else v.positive("sampling_period", sampling_period))
    geometry = _cells_geometry(system)
    common = dict(method=method, loop=loop, system=system, k_range=kr, c_range=cr, corners=tuple(corners))
    origin_cells = [i for i, gm in enumerate(geometry) if gm[2]]
    if not origin_cells or not _same_partition(systems):
        return SampledCertificate(status="not certified", reason=(
            "no cell holds the equilibrium" if not origin_cells else
            "the corners of the box have different partitions (the equilibrium changes side)"),
            solve_seconds=time.perf_counter() - t0, **common)
    data = [_cell_data(s) for s in systems]
    rho = max(_spectral_radius(d[i][0]) for d in data for i in origin_cells)
    common["spectral_radius"] = rho
    if rho >= 1.0:
        where = max(((kk, cc) for kk, cc in corners),
                    key=lambda kc: max(_spectral_radius(data[corners.index(kc)][i][0]) for i in origin_cells))
        at = "" if loop is None else f" at k = {where[0]:g}, c = {where[1]:g}"
        return SampledCertificate(status="not certified", reason=(
            f"the cell holding the equilibrium has spectral radius {rho:.6g} >= 1{at}: the "
            "equilibrium is not asymptotically stable, so no Lyapunov function exists"),
            solve_seconds=time.perf_counter() - t0, **common)
    mid = data[0][origin_cells[0]][0] if loop is None else \
        loop.normalized(*((kr[0] + kr[1]) / 2, (cr[0] + cr[1]) / 2)).cells[origin_cells[0]].A
    S = _scaling(np.asarray(mid, float))
    solvers = [solver] + ([FALLBACK_SOLVER] if fallback and solver != FALLBACK_SOLVER
                          and FALLBACK_SOLVER in installed else [])
    if len(data) > 1 and not _origin_cell_feasible(data, origin_cells[0], S, Ts, solver):
        return SampledCertificate(status="not certified", solve_seconds=time.perf_counter() - t0, reason=(
            "no single quadratic V makes the equilibrium's cell decrease at every corner of the box "
            "(a necessary part of the LMIs of both methods has no strictly feasible point)"),
            scaling=S, **common)
    attempts, best = [], None
    check_points = [(kc, d) for kc, d in zip(corners, data)]
    if loop is not None:
        check_points += [(kc, _cell_data(loop.normalized(*kc))) for kc in inner]
    infeasible = None
    for name in solvers:
        found, info = _solve(geometry, data, method, S, Ts, name)
        attempts.append(info)
        if info.get("status") in ("infeasible", "infeasible_inaccurate"):
            infeasible = info            # a solver's answer, not a failure: no fallback
            break
        if found is None:
            continue
        Pw, u, margin = found
        if margin <= MARGIN_FLOOR and info.get("status") == "optimal":
            best = (Pw, u, margin, None, info)   # no strictly feasible point: the answer
            break
        ver = _verify(loop, system, geometry, check_points, method, S, Ts, Pw, u, rng,
                      trajectories, trajectory_steps)
        best = (Pw, u, margin, ver, info)
        if ver.passed:
            break
    elapsed = time.perf_counter() - t0
    solver_info = {"name": attempts[-1]["name"] if attempts else solver, "attempts": attempts,
                   "status": attempts[-1].get("status") if attempts else None}
    if infeasible is not None:
        return SampledCertificate(status="not certified", solver=solver_info, solve_seconds=elapsed,
                                  reason=f"the LMIs of the {method} method are infeasible "
                                         f"({infeasible['name']}: {infeasible['status']})",
                                  scaling=S, **common)
    if best is None:
        return SampledCertificate(status="numerical trouble", solver=solver_info, solve_seconds=elapsed,
                                  reason="no solver returned a solution", scaling=S, **common)
    Pw, u, margin, ver, info = best
    solver_info.update(name=info["name"], status=info["status"], margin=margin)
    P = _unscale(Pw, S)
    mult = {f"{i + 1}->{j + 1}": val for (i, j), val in u.items()}
    if ver is not None and ver.passed:
        status, reason = "certified", (
            f"{method} quadratic V found (LMI margin t = {margin:.3g}) and verified at "
            f"{len(ver.points)} point(s) of (k, c) and along {ver.trajectories} sampled trajectories")
    elif margin <= MARGIN_FLOOR:
        status, reason = "not certified", (
            f"the LMIs of the {method} method have no strictly feasible point (optimal margin "
            f"t = {margin:.3g})")
    else:
        failed = [key for key, val in ver.lmi.items() if not val.get("passed")]
        status = "numerical trouble"
        reason = ("the solver's matrices failed the independent verification"
                  + (f" ({failed[0]})" if failed else
                     f" (V rose along a sampled trajectory by {ver.max_relative_increase:.3g} relative)"))
    return SampledCertificate(status=status, P=P, multipliers=mult, verification=ver, solver=solver_info,
                              solve_seconds=elapsed, reason=reason, scaling=S, **common)


def _verify(loop, system, geometry, check_points, method, S, Ts, Pw, u, rng, trajectories, steps
            ) -> SampledVerification:
    """At every point (k, c): the LMIs recomputed with NumPy from the returned P and multipliers
    and the cells rebuilt at (k, c); the loop iterated from random states, V decreasing."""
    lmi, ok = {}, True
    for kc, data in check_points:
        label = "system" if loop is None else f"k={kc[0]:.6g}, c={kc[1]:.6g}"
        res, passed = _check_lmis(geometry, data, method, S, Pw, u, Ts, label, LMI_TOLERANCE)
        lmi.update(res)
        ok &= passed
    P = _unscale(Pw, S)
    worst, count, n_traj = -math.inf, 0, 0
    for kc, data in check_points:
        for r in range(trajectories):
            radius = 10.0 ** rng.uniform(-2, 2)
            xi = rng.normal(size=system.n)
            xi *= radius / max(np.linalg.norm(xi), 1e-300)
            if loop is None:
                X = _iterate_pwa(data, geometry, xi, steps)
            else:
                z_star, d = loop.equilibrium(*kc), abs(loop.distance(*kc))
                Z = iterate_loop(loop, z_star + d * xi, steps, *kc)
                X = (Z - z_star) / d
            V = _value(P, geometry, X)
            norms = np.linalg.norm(X, axis=1)
            live = norms[:-1] > 1e-7 * max(norms[0], 1e-300)        # before rounding dominates
            if not np.all(np.isfinite(V)):
                worst = math.inf
                continue
            if np.any(live):
                rel = (V[1:][live] - V[:-1][live]) / np.abs(V[:-1][live])
                worst = max(worst, float(rel.max()))
                count += int(live.sum())
            n_traj += 1
    multipliers_ok = all(np.all(np.asarray(val) >= 0) for val in u.values())
    traj_ok = bool(worst < 0.0) if count else trajectories == 0
    return SampledVerification(passed=bool(ok and multipliers_ok and traj_ok), lmi=lmi,
                               points=tuple(kc for kc, _ in check_points),
                               multipliers_nonnegative=bool(multipliers_ok),
                               max_relative_increase=float(worst), trajectories=n_traj, steps=count)


def _iterate_pwa(data, geometry, x0, steps) -> np.ndarray:
    X = np.empty((steps + 1, x0.size))
    x = np.array(x0, float)
    X[0] = x
    for t in range(steps):
        i = int(_value_cell(geometry, x))
        A, a = data[i]
        x = A @ x + a
        X[t + 1] = x
    return X


def _value_cell(geometry, x) -> int:
    res = [np.min(G @ x + g) if G.size else np.inf for G, g, _ in geometry]
    inside = [i for i, r in enumerate(res) if r >= 0]
    return inside[0] if inside else int(np.argmax(res))


def certify_sampled_law(law: Any, model: Any, *, surface: float, reference: float, lever_arm: float = 0.0,
                        **options: Any) -> SampledCertificate:
    """:func:`certify_sampled` of the law's sampled loop; 'not certified' with the reason when
    the contact force acts on the arm (``lever_arm > 0``: the sampled map is not PWA)."""
    if v.nonnegative("lever_arm", lever_arm) > 0:
        return SampledCertificate(status="not certified", method=options.get("method", "piecewise"),
                                  loop=None, system=None, reason=NOT_PIECEWISE_AFFINE,
                                  k_range=None if options.get("k_range") is None else tuple(options["k_range"]))
    loop = sampled_contact_loop(law, model, surface=surface, reference=reference)
    return certify_sampled(loop, **options)


# --- limits in k ---------------------------------------------------------------------------

def spectral_radius_limit(loop: ContactLoop, *, k_max: float = 1e5, c: float = 0.0,
                          rtol: float = 1e-6, grid: int = 400) -> float:
    """The smallest k in (0, k_max] where the contact cell ``M + f (k e_p + c e_v)^T`` loses
    stability (spectral radius >= 1 discrete, an eigenvalue with Re >= 0 continuous); inf if none.

    A log-spaced scan from ``k_max * 1e-8`` then bisection to ``rtol``.
    """
    k_max = v.positive("k_max", k_max)

    def unstable(kk: float) -> bool:
        A = loop.contact_matrix(kk, c)
        if loop.discrete:
            return _spectral_radius(A) >= 1.0
        return float(np.linalg.eigvals(A).real.max()) >= 0.0

    ks = np.geomspace(k_max * 1e-8, k_max, grid)
    bad = [i for i, kk in enumerate(ks) if unstable(kk)]
    if not bad:
        return math.inf
    i = bad[0]
    if i == 0:
        return float(ks[0])
    lo, hi = float(ks[i - 1]), float(ks[i])
    while hi - lo > rtol * hi:
        mid = math.sqrt(lo * hi)
        lo, hi = (lo, mid) if unstable(mid) else (mid, hi)
    return hi


@dataclass(frozen=True, eq=False)
class SampledKLimit:
    """The certified k range of the sampled loop beside its limits.

    Attributes
    ----------
    k_min : float
        Lower end of the certified ranges (N/rad).
    certified_kmax : float
        Largest kmax with ``[k_min, kmax]`` certified (nan if not even k_min is).
    certificate : SampledCertificate or None
        The certificate of ``[k_min, certified_kmax]``.
    spectral_limit : float
        The smallest k where the discrete contact cell's spectral radius reaches 1.
    simulated_limit : float or None
        The smallest k where the implemented loop stops converging (``converges``), or
        None when no simulation was given; inf if it converged up to ``k_max``.
    evaluations : int
        Certificate searches made.
    """

    k_min: float
    certified_kmax: float
    certificate: SampledCertificate | None
    spectral_limit: float
    simulated_limit: float | None
    evaluations: int

    def to_dict(self) -> dict:
        return {"k_min": self.k_min, "certified_kmax": self.certified_kmax,
                "spectral_limit": self.spectral_limit, "simulated_limit": self.simulated_limit,
                "evaluations": self.evaluations,
                "certificate": None if self.certificate is None else self.certificate.to_dict()}


def sampled_k_limit(loop: ContactLoop, *, k_min: float = 1.0, k_max: float = 1e4,
                    damping_range: tuple[float, float] = (0.0, 0.0), method: str = "piecewise",
                    rtol: float = 0.02, converges: Callable[[np.ndarray], np.ndarray] | None = None,
                    grid: int = 60, simulation_rtol: float = 0.01, solver: str = "CLARABEL",
                    **options: Any) -> SampledKLimit:
    """Bisect for the largest certified kmax of ``[k_min, kmax]``; the limits beside it.

    Parameters
    ----------
    loop : ContactLoop
        The sampled loop (:func:`sampled_contact_loop`).
    k_min, k_max : float
        The ranges searched are ``[k_min, kmax]`` with ``kmax <= k_max`` (N/rad).
    damping_range, method, solver, options
        As :func:`certify_sampled`.
    rtol : float
        Relative width of the final bracket of kmax.
    converges : callable, optional
        ``converges(ks) -> bools``: whether the implemented loop converges at
        each k of an array (a simulation; analysis does not run one itself).
        Its boundary is found on a log grid of ``grid`` points in
        ``[k_min, k_max]`` and refined by bisection to ``simulation_rtol``
        (simulations are cheap beside the LMIs).

    Returns
    -------
    SampledKLimit
    """
    k_min, k_max = _interval("k_min, k_max", (k_min, k_max), positive=True)
    rtol = v.positive("rtol", rtol)
    simulation_rtol = v.positive("simulation_rtol", simulation_rtol)
    spectral = spectral_radius_limit(loop, k_max=max(k_max, 1e5))
    evals = 0

    def cert(hi: float) -> SampledCertificate:
        nonlocal evals
        evals += 1
        return certify_sampled(loop, k_range=(k_min, hi), damping_range=damping_range, method=method,
                               solver=solver, **{"fallback": False, **options})

    best = cert(k_min)
    if not best.certified:
        kmax, best_cert = math.nan, None
    else:
        lo, best_cert = k_min, best
        hi = min(k_max, spectral)
        top = cert(hi) if hi > lo else best
        if top.certified:
            lo, best_cert = hi, top
        else:
            while hi - lo > rtol * hi:
                mid = math.sqrt(lo * hi)
                c = cert(mid)
                if c.certified:
                    lo, best_cert = mid, c
                else:
                    hi = mid
        kmax = lo
    simulated = None
    if converges is not None:
        ks = np.geomspace(k_min, k_max, max(int(grid), 2))
        ok = np.asarray(converges(ks), bool).reshape(-1)
        if ok.shape != ks.shape:
            raise ParameterError(f"converges returned shape {ok.shape}: expected {ks.shape}")
        fails = np.flatnonzero(~ok)
        if fails.size == 0:
            simulated = math.inf
        elif fails[0] == 0:
            simulated = float(ks[0])
        else:
            lo, hi = float(ks[fails[0] - 1]), float(ks[fails[0]])
            while hi - lo > simulation_rtol * hi:
                mid = math.sqrt(lo * hi)
                if bool(np.asarray(converges(np.array([mid])), bool).reshape(-1)[0]):
                    lo = mid
                else:
                    hi = mid
            simulated = hi
    return SampledKLimit(k_min=k_min, certified_kmax=float(kmax), certificate=best_cert,
                         spectral_limit=float(spectral), simulated_limit=simulated, evaluations=evals)
