"""Absolute stability of a Lur'e loop: the Popov and circle criteria, thesis sec. 6.3.

The loop is a strictly proper linear part ``G(s) = C (sI - A)^-1 B`` in negative
feedback with a time-invariant nonlinearity in the sector [0, k]::

    x' = A x - B phi(y),   y = C x,   0 <= phi(y) y <= k y^2.

**Popov criterion.**  With A Hurwitz, the origin is globally asymptotically
stable for every such phi if there is a multiplier q >= 0 with

    Re[(1 + j w q) G(jw)] + 1/k > 0      for all w >= 0.

In the Popov plane (X, Y) = (Re G(jw), w Im G(jw)) this says the Popov curve
lies to the right of the line X - q Y = -1/k, through -1/k with slope 1/q.  The
largest slope certified is ``kmax = sup_q k(q) = -1 / max_q min_w h(w, q)`` with
``h(w, q) = Re G(jw) - q w Im G(jw)``; ``min_w h`` is concave in q.  It is
computed two ways:

* :func:`popov_sweep` -- on frequencies spread over the whole band and packed
  around every lightly damped pole and zero, ``f(q) = min_i h(w_i, q)`` is the
  lower envelope of lines in q; its maximum is found exactly (bisection on the
  slope of the active line, then the intersection of the two lines active on
  either side).  The frequency minima of ``h`` at that q are polished by
  golden-section search and added to the samples, until the sampled optimum and
  the polished minimum agree;
* :func:`popov_lmi` -- the Kalman-Yakubovich-Popov form: the Lur'e-Postnikov
  function ``V = x^T P x + 2 q int_0^y phi`` decreases along the loop, by the
  S-procedure with ``phi (y - phi/k) >= 0``, iff

      [ A^T P + P A          -P B + q A^T C^T + C^T ]
      [ (-P B + q A^T C^T + C^T)^T   -2 q C B - 2/k  ]   <= 0,

  linear in (P, q, 1/k); minimising 1/k is a semidefinite programme (CVXPY with
  Clarabel).

**Circle criterion** for the sector [0, k] with G Hurwitz: ``Re G(jw) > -1/k``,
so ``kmax_circle = -1 / min_w Re G(jw)`` (the Popov criterion with q = 0); it
also covers time-varying phi.  :func:`hurwitz_limit` gives the linear-gain
(Aizerman) bound: the largest k with A - k' B C Hurwitz for every k' in [0, k].
Circle <= Popov <= Hurwitz.

**The thesis' loop (6.8).**  Under u = -L xhat - c F with the one-sided spring
(5.1), ``F = k max(0, x3 - xc)``, the torque c F enters at point A of Fig 6.1 and
the arm position x3 is point B.  The observer sees the whole torque u, so its
error is not excited from A and the transfer from A to B is
``G(s) = [0 0 1 0] (sI - (A - B L))^-1 B`` ("ss(A-B*L, B, [0 0 1 0], 0)",
Fig 6.2).  About any equilibrium the increment of ``c k max(0, .)`` lies in the
sector [0, c k], so the loop is absolutely stable if ``c k < kmax``
(:func:`impedance_popov`).  As in (5.8)-(5.9) the contact force acts on the
loop through the controller only (a measuring-only contact, ``ContactSpring.measuring_only(k)``).

The linear part, the result values and the contact loop's construction are in
:mod:`forcekit.analysis._lure`; the sweep, the circle criterion and the LMI in
:mod:`forcekit.analysis._popov_margins`.  This module combines them
(:func:`popov_criterion`), analyses the thesis' contact loop
(:func:`impedance_popov`) and draws the Popov plot (:func:`plot_popov`).

References
----------
Henriksson 2000, sec. 6.3, eq. (6.8), Figs 6.1-6.2 (c = 0.005 and kmax far
above c k = 0.025 for K = 40, D = 1, R = 1000).  H. K. Khalil, *Nonlinear
Systems*, 3rd ed., Prentice Hall 2002, sec. 7.1 (absolute stability: the circle
criterion, sec. 7.1.1, and the Popov criterion, sec. 7.1.2).  S. Boyd,
L. El Ghaoui, E. Feron and V. Balakrishnan, *Linear Matrix Inequalities in
System and Control Theory*, SIAM 1994, sec. 8.1 (the Lur'e system and the
Popov LMI).  V. M. Popov, "Absolute stability of nonlinear systems of automatic
control", *Automation and Remote Control* 22, 1962.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from .._core import validate as v
from .._core.errors import ParameterError
from ._lure import (
    INACCURATE,
    OPTIMAL,
    TROUBLE,
    CircleMargin,
    LureSystem,
    PopovMargin,
    _num,
    _require_hurwitz,
    contact_lure_system,
    contact_slope,
    hurwitz_limit,
)
from ._popov_margins import (
    _popov_xy,
    check_solver,
    circle_criterion,
    default_frequencies,
    popov_lmi,
    popov_sweep,
)

# The names this module held before it was split stay importable from here
# (LureSystem ... contact_slope and check_solver live in _lure and _popov_margins).
__all__ = [
    "LureSystem",
    "PopovMargin",
    "CircleMargin",
    "PopovAnalysis",
    "ContactPopov",
    "popov_sweep",
    "popov_lmi",
    "popov_criterion",
    "circle_criterion",
    "hurwitz_limit",
    "contact_lure_system",
    "contact_slope",
    "impedance_popov",
    "plot_popov",
    "check_solver",
]


# --- both, and the comparison ---------------------------------------------------------

@dataclass(frozen=True, eq=False)
class PopovAnalysis:
    """Popov (two computations), circle and Hurwitz limits of one Lur'e loop.

    Attributes
    ----------
    system : LureSystem
    sweep : PopovMargin
        The refined frequency sweep (the reported kmax).
    lmi : PopovMargin or None
        The KYP/LMI computation (None when not asked for).
    circle : CircleMargin
    hurwitz : float
        The linear-gain limit (:func:`hurwitz_limit`).
    """

    system: LureSystem
    sweep: PopovMargin
    lmi: PopovMargin | None
    circle: CircleMargin
    hurwitz: float

    @property
    def kmax(self) -> float:
        return self.sweep.kmax

    @property
    def multiplier(self) -> float:
        return self.sweep.multiplier

    @property
    def status(self) -> str:
        """The worse of the two computations' statuses."""
        statuses = [self.sweep.status] + ([self.lmi.status] if self.lmi is not None else [])
        for s in (TROUBLE, INACCURATE):
            if s in statuses:
                return s
        return OPTIMAL

    @property
    def relative_difference(self) -> float:
        """|kmax_sweep - kmax_lmi| / kmax_sweep (0 when both are infinite; nan without the LMI)."""
        if self.lmi is None or not (self.sweep.ok and self.lmi.ok):
            return math.nan
        a, b = self.sweep.kmax, self.lmi.kmax
        if math.isinf(a) and math.isinf(b):
            return 0.0
        if math.isinf(a) or math.isinf(b):
            return math.inf
        return abs(a - b) / abs(a)

    def to_dict(self) -> dict[str, Any]:
        return {"kmax": _num(self.kmax), "multiplier": _num(self.multiplier),
                "circle_kmax": _num(self.circle.kmax), "hurwitz_kmax": _num(self.hurwitz),
                "kmax_sweep": _num(self.sweep.kmax),
                "kmax_lmi": _num(self.lmi.kmax) if self.lmi is not None else None,
                "multiplier_lmi": _num(self.lmi.multiplier) if self.lmi is not None else None,
                "relative_difference": _num(self.relative_difference), "status": self.status,
                "sweep": self.sweep.to_dict(),
                "lmi": self.lmi.to_dict() if self.lmi is not None else None,
                "circle": self.circle.to_dict()}


def popov_criterion(system: LureSystem, *, method: str = "both", solver: str = "CLARABEL") -> PopovAnalysis:
    """The Popov margin by sweep (and LMI), with the circle and Hurwitz limits.

    Parameters
    ----------
    system : LureSystem
    method : {'both', 'sweep'}
        'both' also solves the LMI (:func:`popov_lmi`) for comparison.
    solver : str
        CVXPY solver of the LMI.
    """
    if method not in ("both", "sweep"):
        raise ParameterError(f"method = {method!r}: expected 'both' or 'sweep'")
    _require_hurwitz(system, "popov_criterion")
    if method == "both":
        check_solver(solver)
    sweep = popov_sweep(system)
    lmi = popov_lmi(system, solver=solver) if method == "both" else None
    return PopovAnalysis(system=system, sweep=sweep, lmi=lmi, circle=circle_criterion(system),
                         hurwitz=hurwitz_limit(system))


# --- the thesis' contact loop ------------------------------------------------------------

@dataclass(frozen=True, eq=False)
class ContactPopov:
    """Popov analysis of observer-based impedance control (6.8) in contact (Fig 6.2).

    Attributes
    ----------
    feedback : StateFeedbackDesign
    k : float
        Environment stiffness (N/rad).
    c : float
        Force scaling of (6.8) (Nm/N).
    slope : float
        c k, the sector of the contact nonlinearity as seen by the loop.
    analysis : PopovAnalysis
    """

    feedback: Any
    k: float
    c: float
    slope: float
    analysis: PopovAnalysis

    @property
    def kmax(self) -> float:
        return self.analysis.kmax

    @property
    def multiplier(self) -> float:
        return self.analysis.multiplier

    @property
    def circle_kmax(self) -> float:
        return self.analysis.circle.kmax

    @property
    def certified(self) -> bool:
        """The contact loop is absolutely stable by Popov: c k < kmax (and no solver failed)."""
        return self.analysis.status != TROUBLE and self.analysis.sweep.certifies(self.slope)

    @property
    def margin(self) -> float:
        """kmax / (c k): how many times stiffer the environment may get."""
        return self.kmax / self.slope if self.slope > 0 else math.inf

    def to_dict(self) -> dict[str, Any]:
        """What ``forcekit certify popov --json`` prints."""
        a = self.analysis
        return {"kmax": _num(self.kmax), "multiplier": _num(self.multiplier), "slope": self.slope,
                "c": self.c, "circle_kmax": _num(self.circle_kmax),
                "certified": self.certified, "margin": _num(self.margin),
                "hurwitz_kmax": _num(a.hurwitz), "status": a.status,
                "kmax_sweep": _num(a.sweep.kmax),
                "kmax_lmi": _num(a.lmi.kmax) if a.lmi is not None else None,
                "multiplier_lmi": _num(a.lmi.multiplier) if a.lmi is not None else None,
                "relative_difference": _num(a.relative_difference),
                "critical_frequencies": [float(w) for w in a.sweep.critical_frequencies],
                "K": self.feedback.K, "D": self.feedback.D, "R": self.feedback.R, "k": self.k,
                "solve_seconds": {"sweep": a.sweep.solve_seconds,
                                  "lmi": a.lmi.solve_seconds if a.lmi is not None else None}}


def impedance_popov(model, K: float, D: float, R: float = 1000.0, q3: float = 0.01, q4: float = 0.01, *,
                    k: float = 5.0, force_scaling: float | None = None, method: str = "both",
                    solver: str = "CLARABEL", feedback=None) -> ContactPopov:
    """Popov analysis of the thesis' contact loop (6.8) for LQR weights (K, D, R).

    Parameters
    ----------
    model : TwoMassJoint
    K, D, R, q3, q4 : float
        LQR weights of (6.1)-(6.2), Qc = diag(K, D, q3, q4).
    k : float
        Environment stiffness (N/rad); the thesis' screen: 5.
    force_scaling : float, optional
        c; default (l1 + l3)/K, as the thesis.
    method, solver
        As :func:`popov_criterion`.
    feedback : StateFeedbackDesign, optional
        A ready design instead of (K, D, R, q3, q4).

    Returns
    -------
    ContactPopov
        For K = 40, D = 1, R = 1000: c = 0.005, c k = 0.025 and kmax far above it.

    References
    ----------
    Henriksson 2000, sec. 6.3 and Fig 6.2.
    """
    from ..control import lqr_design

    fb = feedback if feedback is not None else lqr_design(model, K, D, R, q3, q4)
    c = float(fb.c) if force_scaling is None else v.nonnegative("force_scaling", force_scaling)
    if not math.isfinite(c):
        raise ParameterError(f"K = {fb.K!r}: c = (l1 + l3)/K is undefined; give force_scaling")
    slope = contact_slope(c, k)
    analysis = popov_criterion(contact_lure_system(model, fb), method=method, solver=solver)
    return ContactPopov(feedback=fb, k=float(k), c=c, slope=slope, analysis=analysis)


# --- the Popov plot (Fig 6.2) -------------------------------------------------------------

def plot_popov(system_or_analysis, margin: PopovMargin | None = None, *, slope: float | None = None,
               frequencies=None, xlim=None, ylim=None, title: str | None = None, ax=None):
    """The Popov plot (Re G(iw), w Im G(iw)) with the Popov line through -1/kmax (Fig 6.2).

    Parameters
    ----------
    system_or_analysis : LureSystem, PopovAnalysis or ContactPopov
    margin : PopovMargin, optional
        Whose line to draw; default the analysis' sweep (computed if needed).
    slope : float, optional
        A sector slope to mark (-1/slope on the real axis), e.g. c k.
    xlim, ylim : tuple, optional
        Axis limits; default the thesis' window when it shows the line, else automatic.
    title : str, optional
        Default ``"Popov plot for <system name>"``.
    ax : matplotlib Axes, optional

    Returns
    -------
    matplotlib.figure.Figure
    """
    if isinstance(system_or_analysis, ContactPopov):
        slope = system_or_analysis.slope if slope is None else slope
        system_or_analysis = system_or_analysis.analysis
    if isinstance(system_or_analysis, PopovAnalysis):
        system, margin = system_or_analysis.system, margin or system_or_analysis.sweep
    else:
        system = system_or_analysis
    if margin is None:
        margin = popov_sweep(system)
    if ax is None:
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure

        fig = Figure(figsize=(6.4, 4.8), layout="constrained")
        FigureCanvasAgg(fig)
        ax = fig.subplots()
    else:
        fig = ax.figure
    w = default_frequencies(system, n=6000, per_resonance=401) if frequencies is None else np.asarray(frequencies)
    X, Y = _popov_xy(system, w)
    ax.plot(X, Y, color="black", linewidth=1.0)
    k, q = margin.kmax, margin.multiplier
    lo = min(float(X.min()), -1.0 / k if math.isfinite(k) else 0.0)
    if xlim is None:
        # the thesis' window for Fig 6.2 (-0.8 .. 0.4 around a minimum of about -0.6)
        xlim = (1.3 * lo, -0.65 * lo) if lo < 0 else (float(X.min()), float(X.max()))
    if ylim is None:
        inside = (X >= xlim[0]) & (X <= xlim[1])
        ym = float(np.abs(Y[inside]).max()) if inside.any() else float(np.abs(Y).max())
        ylim = (-1.05 * ym, 1.05 * ym)
    ax.set_xlim(*xlim)
    ax.set_ylim(*ylim)
    if math.isfinite(k):
        x0 = -1.0 / k
        xs = np.array(xlim)
        if q > 0:
            ax.plot(xs, (xs - x0) / q, color="black", linewidth=0.8, linestyle="--")
        else:
            ax.axvline(x0, color="black", linewidth=0.8, linestyle="--")
        ax.plot([x0], [0.0], marker="o", color="black", markersize=3)
        ax.annotate(r"$-\frac{1}{k_{max}}$", xy=(x0, 0.0), xytext=(-28, 10), textcoords="offset points",
                    fontsize="medium")
    if slope is not None and slope > 0 and -1.0 / slope >= xlim[0]:
        ax.plot([-1.0 / slope], [0.0], marker="x", color="0.4")
    ax.axhline(0.0, color="0.75", linewidth=0.5)
    ax.axvline(0.0, color="0.75", linewidth=0.5)
    ax.set_xlabel(r"Re G(i $\omega$)")
    ax.set_ylabel(r"$\omega$ Im G(i $\omega$)")
    ax.set_title(title if title is not None else f"Popov plot for {system.name or 'G(s)'}", fontsize="medium")
    return fig
