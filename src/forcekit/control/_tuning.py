"""Choosing the LQR weights K, D of Qc = diag(K, D, q3, q4) for a stiffness and a damping.

The thesis picks K and D by hand ("it was shown how to choose the design
matrices to achieve different stiffness and damping", sec. 6.5); here they are
found by one-dimensional root finding on the LQR design (6.1)-(6.2).

Stiffness.  The two-mass joint (4.5) has a rigid-body mode v = [1, 0, 1, 0]
(A v = 0).  Multiplying the Riccati equation by v^T ... v gives
(B^T Pc v)^2 = R v^T Qc v, so for the diagonal Qc (positive root: the loop is
stable)

    l1 + l3 = L v = sqrt((K + q3) / R),

exactly: the servo stiffness grows monotonically with K, does not depend on D
or q4, and its reachable range is [sqrt(q3/R), inf).  :func:`tune_weights`
does not rely on this (it root-finds on K, so it also serves models without
the mode); the identity is the reference its result is checked against.

Damping.  The damping ratio is that of the dominant second-order factor of the
state-feedback loop A - B L (see :func:`dominant_damping_ratio`).  It rises
monotonically with D on the thesis' plant for K up to about 1e5; the smallest
reachable value is the one at D = 0.

References
----------
Henriksson 2000, eqs. (5.6), (6.1)-(6.2), (6.8)-(6.9), secs. 6.3 and 6.5.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .._core import validate as v
from .._core.errors import ParameterError
from ._lqr import StateFeedbackDesign, lqr_design

__all__ = ["TuningResult", "tune_weights", "dominant_damping_ratio"]

#: Largest weights searched (beyond them the Riccati solution loses accuracy).
K_MAX = 1e10
D_MAX = 1e6
_D_GRID = np.concatenate([[0.0], np.logspace(-6, math.log10(D_MAX), 49)])  # 4 points a decade
_RTOL = 1e-10  # relative accuracy the root finders must reach


@dataclass(frozen=True, eq=False)
class TuningResult:
    """Weights that give a requested stiffness and damping ratio.

    Attributes
    ----------
    design : StateFeedbackDesign
        The LQR design with Qc = diag(K, D, q3, q4).
    K, D : float
        The weights found.
    achieved_stiffness : float
        For ``law='compliance'`` the servo stiffness l1 + l3 (Nm/rad); for
        ``law='impedance'`` the stationary stiffness (l1 + l3)/c = K against the
        force (N/rad), eq. (5.6).
    achieved_damping_ratio : float
        Damping ratio of the dominant second-order factor of A - B L.
    law : str
        'compliance' or 'impedance'.
    """

    design: StateFeedbackDesign
    K: float
    D: float
    achieved_stiffness: float
    achieved_damping_ratio: float
    law: str


def dominant_damping_ratio(poles) -> tuple[float, float]:
    """Damping ratio and natural frequency of the dominant second-order factor.

    The dominant pole p1 is the one of smallest modulus (lowest natural
    frequency).  Its partner p2 is its conjugate if p1 is complex, else the
    next real pole by modulus, and the factor (s - p1)(s - p2) is written
    s^2 + 2 zeta w s + w^2:

        w = sqrt(p1 p2),   zeta = -(p1 + p2) / (2 w).

    For a complex pair this is the usual zeta = -Re p1 / |p1| (< 1); for two
    real poles -a, -b it is (a + b) / (2 sqrt(a b)) >= 1, the ratio of the
    overdamped factor, which joins the complex case continuously at the double
    pole (zeta = 1).

    The modulus, not the real part, picks the pair: on the two-mass joint the
    lightly damped flexible mode near 140 rad/s can have the smaller real part,
    but D acts on the low-frequency servo mode this ratio describes.

    Parameters
    ----------
    poles : array_like of complex
        Poles of a stable real system (left half-plane, none at 0).

    Returns
    -------
    zeta, w : float

    Raises
    ------
    ParameterError
        A pole at 0, or a real dominant pole without a second real pole.
    """
    p = np.asarray(poles, dtype=complex).reshape(-1)
    if p.size < 2 or not np.all(np.isfinite(p)):
        raise ParameterError(f"poles = {p.tolist()}: expected at least two finite poles")
    order = np.argsort(np.abs(p), kind="stable")
    p1 = p[order[0]]
    if abs(p1) == 0:
        raise ParameterError("poles: a pole at 0 has no damping ratio")
    is_real = np.abs(p.imag) <= 1e-9 * np.abs(p)
    if not is_real[order[0]]:
        p2 = np.conj(p1)
    else:
        rest = [i for i in order[1:] if is_real[i]]
        if not rest:
            raise ParameterError(
                f"poles = {p.tolist()}: the dominant pole {p1.real:.6g} is real and has no real "
                "partner, so there is no dominant second-order factor")
        p1, p2 = p1.real, p[rest[0]].real
    w = math.sqrt(float((p1 * p2).real))
    return float(-(p1 + p2).real / (2.0 * w)), w


def _design(model, K, D, R, q3, q4) -> StateFeedbackDesign:
    return lqr_design(model, K=K, D=D, R=R, q3=q3, q4=q4)


def _zeta(model, K, D, R, q3, q4) -> float:
    return dominant_damping_ratio(_design(model, K, D, R, q3, q4).closed_loop_poles)[0]


def _solve_K(model, stiffness, D, R, q3, q4) -> float:
    """K with l1 + l3 = stiffness: bracket from K = 0 upwards by decades, then brentq."""
    def f(K):
        return _design(model, K, D, R, q3, q4).servo_stiffness - stiffness

    # with q3 = 0, K = 0 leaves the rigid-body mode unweighted: start at the
    # smallest K (by decades) for which the Riccati equation is solvable
    for K_lo in (0.0, 1e-9, 1e-6, 1e-3):
        try:
            lo_val = f(K_lo) + stiffness
            break
        except ParameterError:
            continue
    else:
        lo_val = f(1.0) + stiffness  # raises the Riccati error
    if abs(lo_val - stiffness) <= _RTOL * stiffness:
        return K_lo
    if stiffness < lo_val:
        raise ParameterError(
            f"stiffness = {stiffness:.6g} Nm/rad: outside the reachable range [{lo_val:.6g}, "
            f"{f(K_MAX) + stiffness:.6g}] Nm/rad of l1 + l3 for K in [{K_lo:g}, {K_MAX:g}] with "
            f"D = {D:.6g}, R = {R:g}, q3 = {q3:g}, q4 = {q4:g} (the lower end is sqrt(q3/R) on the "
            "two-mass joint)")
    K_min, K_hi = K_lo, 1e-3
    while f(K_hi) < 0:
        if K_hi >= K_MAX:
            raise ParameterError(
                f"stiffness = {stiffness:.6g} Nm/rad: outside the reachable range [{lo_val:.6g}, "
                f"{f(K_MAX) + stiffness:.6g}] Nm/rad of l1 + l3 for K in [{K_min:g}, {K_MAX:g}] with "
                f"D = {D:.6g}, R = {R:g}, q3 = {q3:g}, q4 = {q4:g}")
        K_lo, K_hi = K_hi, min(10.0 * K_hi, K_MAX)
    from scipy.optimize import brentq  # scipy.optimize costs ~0.3 s to import: only here

    return brentq(f, K_lo, K_hi, xtol=1e-300, rtol=1e-14, maxiter=200)


def _solve_D(model, zeta, K, R, q3, q4) -> float:
    """D with the dominant damping ratio zeta: first sign change on a log grid, then brentq."""
    vals = []
    for i, D in enumerate(_D_GRID):
        z = _zeta(model, K, D, R, q3, q4)
        vals.append(z)
        if abs(z - zeta) <= _RTOL * zeta:
            return float(D)
        if i > 0 and (vals[-2] - zeta) * (z - zeta) < 0:
            def g(Dx):
                return _zeta(model, K, Dx, R, q3, q4) - zeta

            from scipy.optimize import brentq

            D_root = brentq(g, _D_GRID[i - 1], D, xtol=1e-300, rtol=1e-14, maxiter=200)
            achieved = g(D_root) + zeta
            if abs(achieved - zeta) > 1e-8 * zeta:
                raise ParameterError(
                    f"damping_ratio = {zeta:.6g}: not reachable for K = {K:.6g}: the dominant pole pair "
                    f"changes near D = {D_root:.6g} and the ratio jumps across the request "
                    f"(it reaches {achieved:.6g} there)")
            return float(D_root)
    raise ParameterError(
        f"damping_ratio = {zeta:.6g}: outside the reachable range [{min(vals):.6g}, {max(vals):.6g}] "
        f"for D in [0, {D_MAX:g}] with K = {K:.6g}, R = {R:g}, q3 = {q3:g}, q4 = {q4:g}")


def tune_weights(model, stiffness: float, damping_ratio: float | None = None, *, R: float = 1000.0,
                 q3: float = 0.01, q4: float = 0.01, law: str = "compliance") -> TuningResult:
    """LQR weights K, D for a requested stiffness and damping ratio.

    Parameters
    ----------
    model : TwoMassJoint
        The plant (``A``, ``B``).
    stiffness : float
        ``law='compliance'`` (6.9): the servo stiffness l1 + l3 (Nm/rad), the
        static torque the loop returns per rad of deflection; K is found by root
        finding (brentq) on l1 + l3, which grows monotonically with K.
        ``law='impedance'`` (6.8): the stationary stiffness against the force
        (N/rad) in the sense of (5.6).  With the force scaling c = (l1 + l3)/K
        every weight K gives exactly stiffness K, so K = ``stiffness`` and only
        D is tuned.
    damping_ratio : float, optional
        Damping ratio of the dominant second-order factor of A - B L (see
        :func:`dominant_damping_ratio`; values above 1 describe two real
        dominant poles).  D is found by brentq on a bracket located on a
        logarithmic grid of D in [0, 1e6].  None keeps the thesis' D = 1.
        This is the damping of the state-feedback loop with the true state and
        no contact; a surface adds the feedback c k x3 (impedance) or the
        load torque, and the observer adds its own poles.
    R, q3, q4 : float
        The fixed weights (thesis: 1000, 0.01, 0.01).
    law : {'compliance', 'impedance'}
        Which meaning ``stiffness`` has.

    Returns
    -------
    TuningResult

    Raises
    ------
    ParameterError
        A request outside the reachable range for the given R, q3, q4 (the
        message names the quantity, its value and the range), or bad arguments.

    Notes
    -----
    On the two-mass joint l1 + l3 = sqrt((K + q3)/R) exactly (see the module
    notes), so the stiffness does not depend on D and one pass of "K for the
    stiffness, then D for the damping" suffices; for other models the two
    searches alternate until both hold.

    References
    ----------
    Henriksson 2000, eqs. (5.6), (6.1)-(6.2), (6.8)-(6.9), sec. 6.3.
    """
    stiffness = v.positive("stiffness", stiffness)
    zeta = None if damping_ratio is None else v.positive("damping_ratio", damping_ratio)
    R = v.positive("R", R)
    q3, q4 = v.nonnegative("q3", q3), v.nonnegative("q4", q4)
    if law not in ("compliance", "impedance"):
        raise ParameterError(f"law = {law!r}: expected 'compliance' or 'impedance'")

    D = 1.0
    if law == "impedance":
        K = stiffness
        if zeta is not None:
            D = _solve_D(model, zeta, K, R, q3, q4)
    else:
        K = _solve_K(model, stiffness, D, R, q3, q4)
        if zeta is not None:
            for _ in range(20):
                D = _solve_D(model, zeta, K, R, q3, q4)
                s = _design(model, K, D, R, q3, q4).servo_stiffness
                if abs(s - stiffness) <= _RTOL * stiffness:
                    break
                K = _solve_K(model, stiffness, D, R, q3, q4)
            else:
                raise ParameterError(
                    f"stiffness = {stiffness:.6g} with damping_ratio = {zeta:.6g}: the searches for K "
                    "and D did not settle on a common solution")
    design = _design(model, K, D, R, q3, q4)
    # impedance: the stationary stiffness of (5.6) under c = (l1 + l3)/K, i.e. K itself
    achieved_s = design.servo_stiffness / design.c if law == "impedance" else design.servo_stiffness
    zeta_a = dominant_damping_ratio(design.closed_loop_poles)[0]
    for name, want, got in (("stiffness", stiffness, achieved_s), ("damping_ratio", zeta, zeta_a)):
        if want is not None and abs(got - want) > 1e-8 * want:
            raise ParameterError(
                f"{name} = {want:.6g}: the weights found (K = {K:.6g}, D = {D:.6g}) give {got:.10g}; "
                "the Riccati solution is not accurate enough at this end of the range")
    return TuningResult(design=design, K=float(K), D=float(D), achieved_stiffness=float(achieved_s),
                        achieved_damping_ratio=float(zeta_a), law=law)
