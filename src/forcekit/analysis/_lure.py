"""The Lur'e loop as values: its linear part, the margins of the criteria, the contact loop.

Inside: :class:`LureSystem`, the strictly proper linear part
``G(s) = C (sI - A)^-1 B`` of a loop ``u = -phi(y)`` (poles, zeros, frequency
response, realisations from transfer functions and python-control); its
linear-gain (Aizerman) limit :func:`hurwitz_limit`; the result values
:class:`PopovMargin` and :class:`CircleMargin` with their numerical statuses;
and the thesis' contact loop (6.8) as a Lur'e system
(:func:`contact_lure_system`, :func:`contact_slope`).  The margins are computed
in :mod:`forcekit.analysis._popov_margins`; the criteria, and the notes on the
method, are in :mod:`forcekit.analysis._popov`.

References
----------
Henriksson 2000, sec. 6.3, eq. (6.8), Figs 6.1-6.2.  H. K. Khalil, *Nonlinear
Systems*, 3rd ed., Prentice Hall 2002, sec. 7.1 (absolute stability: the circle
criterion, sec. 7.1.1, and the Popov criterion, sec. 7.1.2).  S. Boyd,
L. El Ghaoui, E. Feron and V. Balakrishnan, *Linear Matrix Inequalities in
System and Control Theory*, SIAM 1994, sec. 8.1 (the Lur'e system).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy import linalg

from .._core import validate as v
from .._core.errors import ParameterError

__all__ = [
    "LureSystem",
    "PopovMargin",
    "CircleMargin",
    "hurwitz_limit",
    "contact_lure_system",
    "contact_slope",
]

#: Numerical statuses of a margin: a solved problem, or a solver failure.
OPTIMAL, INACCURATE, TROUBLE = "optimal", "optimal (inaccurate)", "numerical trouble"


# --- the linear part ------------------------------------------------------------

@dataclass(frozen=True, eq=False)
class LureSystem:
    """The linear part ``G(s) = C (sI - A)^-1 B`` of a Lur'e loop ``u = -phi(y)``.

    Parameters
    ----------
    A : array_like (n, n)
        Dynamics; the criteria need A Hurwitz.
    B : array_like (n,)
        Input column (where -phi(y) enters).
    C : array_like (n,)
        Output row (the argument y of phi).
    name : str
        A label for figures, e.g. ``"ss(A-B*L,B,[0 0 1 0],0)"``.
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    name: str = ""

    def __post_init__(self) -> None:
        A = v.matrix("LureSystem.A", self.A, (None, None))
        n = A.shape[0]
        if A.shape != (n, n) or n == 0:
            raise ParameterError(f"LureSystem.A has shape {A.shape}: expected a square matrix")
        B = v.matrix("LureSystem.B", np.reshape(np.asarray(self.B, float), (1, -1)), (1, n)).reshape(n)
        C = v.matrix("LureSystem.C", np.reshape(np.asarray(self.C, float), (1, -1)), (1, n)).reshape(n)
        object.__setattr__(self, "A", v.frozen(A))
        object.__setattr__(self, "B", v.frozen(B))
        object.__setattr__(self, "C", v.frozen(C))

    @classmethod
    def from_transfer_function(cls, num, den, name: str = "") -> LureSystem:
        """A realisation of the strictly proper ``num(s)/den(s)`` (coefficients, highest power first)."""
        from scipy import signal

        num = np.trim_zeros(np.atleast_1d(np.asarray(num, float)), "f")
        den = np.trim_zeros(np.atleast_1d(np.asarray(den, float)), "f")
        if den.size == 0 or num.size >= den.size:
            raise ParameterError(f"G = {num.tolist()}/{den.tolist()}: expected a strictly proper "
                                 "transfer function (degree of num < degree of den)")
        A, B, C, D = signal.tf2ss(num, den)
        return cls(A, B.ravel(), C.ravel(), name)

    @classmethod
    def from_control(cls, sys, name: str = "") -> LureSystem:
        """From a SISO ``control.StateSpace`` or ``control.TransferFunction`` with D = 0."""
        import control

        ss = control.ss(sys)
        if ss.ninputs != 1 or ss.noutputs != 1:
            raise ParameterError(f"system with {ss.ninputs} inputs, {ss.noutputs} outputs: expected SISO")
        if not ss.isctime():
            raise ParameterError("discrete-time system: expected a continuous-time one")
        if np.any(np.asarray(ss.D) != 0):
            raise ParameterError(f"D = {np.asarray(ss.D).tolist()}: expected a strictly proper system (D = 0)")
        return cls(np.asarray(ss.A), np.asarray(ss.B).ravel(), np.asarray(ss.C).ravel(), name)

    @property
    def order(self) -> int:
        return self.A.shape[0]

    @property
    def poles(self) -> np.ndarray:
        return np.linalg.eigvals(self.A)

    @property
    def zeros(self) -> np.ndarray:
        """Finite transmission zeros (generalised eigenvalues of the Rosenbrock pencil)."""
        n = self.order
        M = np.block([[self.A, self.B[:, None]], [self.C[None, :], np.zeros((1, 1))]])
        N = np.zeros((n + 1, n + 1))
        N[:n, :n] = np.eye(n)
        z = linalg.eigvals(M, N)
        return z[np.isfinite(z)]

    def is_hurwitz(self) -> bool:
        return bool(np.all(self.poles.real < 0))

    def frequency_response(self, w) -> np.ndarray:
        """G(jw) for an array of frequencies w (rad/s)."""
        w = np.atleast_1d(np.asarray(w, float))
        n = self.order
        M = 1j * w[:, None, None] * np.eye(n) - self.A
        x = np.linalg.solve(M, np.broadcast_to(self.B.astype(complex)[:, None], (w.size, n, 1)))
        return x[:, :, 0] @ self.C

    def closed_loop(self, k: float) -> np.ndarray:
        """A - k B C: the loop with the linear gain phi(y) = k y."""
        return self.A - float(k) * np.outer(self.B, self.C)

    def to_control(self):
        """As a ``control.StateSpace``."""
        import control

        return control.ss(self.A, self.B[:, None], self.C[None, :], 0)


def _require_hurwitz(system: LureSystem, what: str) -> None:
    if not isinstance(system, LureSystem):
        raise ParameterError(f"system = {system!r}: expected a LureSystem")
    p = system.poles
    if not np.all(p.real < 0):
        worst = p[np.argmax(p.real)]
        raise ParameterError(
            f"{what}: the linear part has the pole {worst:.4g} (real part >= 0): expected A Hurwitz "
            "(the sector [0, k] criteria need a stable linear part; shift a pole with a loop "
            "transformation first)")


# --- the linear-gain limit ---------------------------------------------------------

def hurwitz_limit(system: LureSystem) -> float:
    """The largest k with A - k' B C Hurwitz for all k' in [0, k] (linear gains only).

    A pole crosses the imaginary axis at gain k' > 0 where ``1 + k' G(jw) = 0``:
    at the frequencies where Im G(jw) = 0 and Re G(jw) < 0, with k' = -1/Re G.
    Those frequencies are the real roots of Im[N(jw) D(-jw)] for G = N/D; the
    smallest such k' is the limit (inf if there is none).  This is the Aizerman
    bound, which no sector criterion can exceed.
    """
    _require_hurwitz(system, "hurwitz_limit")
    import control

    tf = control.tf(system.to_control())
    num = np.real(np.asarray(tf.num[0][0], float))
    den = np.real(np.asarray(tf.den[0][0], float))
    # p(jw) with p(s) = sum c_i s^i  ->  polynomial in w with complex coefficients
    def jw_poly(c):
        deg = c.size - 1
        return np.array([ci * (1j) ** (deg - i) for i, ci in enumerate(c)])
    Nj, Dj = jw_poly(num), jw_poly(den)
    im = np.imag(np.polymul(Nj, np.conj(Dj)))   # D(-jw) = conj(D(jw)) for real w
    im[np.abs(im) <= 1e-13 * np.abs(im).max(initial=0.0)] = 0.0
    im = np.trim_zeros(im, "f")
    roots = np.roots(im) if im.size > 1 else np.empty(0)
    candidates = []
    for r in roots:
        if abs(r.imag) <= 1e-7 * max(1.0, abs(r)) and r.real > 0:
            g = complex(system.frequency_response([r.real])[0])
            if g.real < 0 and abs(g.imag) <= 1e-6 * abs(g):
                candidates.append(-1.0 / g.real)
    g0 = float(system.frequency_response([0.0])[0].real)
    if g0 < 0:                                 # a real pole through the origin at k' = -1/G(0)
        candidates.append(-1.0 / g0)
    # a crossing counts if the loop is unstable just above it (rounding makes spurious roots)
    for k in sorted(candidates):
        if np.max(np.linalg.eigvals(system.closed_loop(k * (1 + 1e-6))).real) > 0:
            return float(k)
    return math.inf


# --- results --------------------------------------------------------------------

@dataclass(frozen=True, eq=False)
class PopovMargin:
    """The largest sector [0, kmax] the Popov criterion certifies, and its multiplier.

    Attributes
    ----------
    kmax : float
        Supremum of the certified slopes (inf: every finite slope; nan: the
        computation failed, see ``status``).
    multiplier : float
        The Popov multiplier q (s) that attains kmax (the middle of the optimal
        interval ``multiplier_range`` when the optimum is flat).
    multiplier_range : tuple of float
        Interval of q over which the optimum is attained (to 1e-9 relative).
    method : {'sweep', 'lmi'}
    status : str
        ``'optimal'``, ``'optimal (inaccurate)'`` or ``'numerical trouble'``.
    critical_frequencies : ndarray
        Frequencies (rad/s) where the Popov curve touches the Popov line (sweep).
    multiplier_at_bound : bool
        The optimum reached the largest q tried: kmax may grow without bound as
        q -> inf (e.g. second-order G); kmax is then a lower bound.
    P : ndarray or None
        The Lyapunov matrix of the LMI (lmi), in the original coordinates.
    solver : dict
        Solver name, status and settings (lmi); the LP's (sweep).
    solve_seconds : float
        Wall time of the computation (s).
    message : str
        What went wrong, when ``status`` is not optimal.
    """

    kmax: float
    multiplier: float
    method: str
    status: str = OPTIMAL
    multiplier_range: tuple[float, float] = (math.nan, math.nan)
    critical_frequencies: np.ndarray = field(default_factory=lambda: v.frozen(np.empty(0)))
    multiplier_at_bound: bool = False
    P: np.ndarray | None = None
    solver: dict[str, Any] = field(default_factory=dict)
    solve_seconds: float = 0.0
    iterations: int = 0
    message: str = ""

    @property
    def ok(self) -> bool:
        return self.status != TROUBLE and not math.isnan(self.kmax)

    def certifies(self, slope: float) -> bool:
        """True if the sector [0, slope] is certified (slope < kmax)."""
        return bool(self.ok and float(slope) < self.kmax)

    def to_dict(self) -> dict[str, Any]:
        return {"kmax": _num(self.kmax), "multiplier": _num(self.multiplier), "method": self.method,
                "status": self.status, "multiplier_range": [_num(x) for x in self.multiplier_range],
                "critical_frequencies": [float(w) for w in self.critical_frequencies],
                "multiplier_at_bound": self.multiplier_at_bound, "solver": dict(self.solver),
                "solve_seconds": self.solve_seconds, "message": self.message}


@dataclass(frozen=True, eq=False)
class CircleMargin:
    """Circle criterion for the sector [0, k]: ``kmax = -1 / min_w Re G(jw)``.

    Attributes
    ----------
    kmax : float
        Largest certified slope (inf when Re G >= 0 everywhere).
    frequency : float
        Where Re G(jw) is smallest (rad/s).
    min_real : float
        That smallest real part.
    """

    kmax: float
    frequency: float
    min_real: float

    def certifies(self, slope: float) -> bool:
        return bool(float(slope) < self.kmax)

    def to_dict(self) -> dict[str, Any]:
        return {"kmax": _num(self.kmax), "frequency": self.frequency, "min_real": self.min_real}


def _num(x: float) -> float | None:
    """JSON-safe: inf and nan become None."""
    x = float(x)
    return x if math.isfinite(x) else None


# --- the thesis' contact loop ------------------------------------------------------------

def contact_lure_system(model, feedback) -> LureSystem:
    """The linear part seen by the contact force under (6.8): ss(A - B L, B, [0 0 1 0], 0).

    Parameters
    ----------
    model : TwoMassJoint
    feedback : StateFeedbackDesign
        L (from :func:`forcekit.control.lqr_design` for ``model``).

    References
    ----------
    Henriksson 2000, Figs 6.1-6.2.
    """
    A = np.asarray(model.A, float)
    B = np.asarray(model.B, float).reshape(-1)
    L = np.asarray(feedback.L, float).reshape(-1)
    if A.shape != (4, 4) or L.shape != (4,):
        raise ParameterError(f"model A {A.shape}, feedback L {L.shape}: expected the two-mass layout "
                             "x = [phi1, w1, phi2, w2]")
    if not np.allclose(np.asarray(feedback.A), A, rtol=1e-12, atol=0):
        raise ParameterError("feedback was designed for another model (its A differs from model.A)")
    return LureSystem(A - np.outer(B, L), B, np.array([0.0, 0.0, 1.0, 0.0]),
                      name="ss(A-B*L,B,[0 0 1 0],0)")


def contact_slope(c: float, k: float) -> float:
    """The sector slope c k of the contact term c F, F = k max(0, x3 - xc), under (6.8).

    About any equilibrium, c k max(0, y + d) - c k max(0, d) lies in [0, c k] y.
    """
    return v.nonnegative("c", c) * v.positive("k", k)
