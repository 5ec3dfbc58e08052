"""The impedance-controlled joint in contact as a piecewise affine system, eqs. (5.7)-(5.9).

With the plant (4.7) ``x' = A x + B u``, the one-sided spring (5.1)
``F = k (x3 - xc)`` for ``x3 > xc`` (else 0) and the impedance output (5.2)
``yi = K (xr - x1) - D x2 - F``, P control (5.3) ``u = Kc yi`` and PI control
(5.4) ``u = Kc (yi + x5 / Ti)``, ``x5' = yi`` give, in the states relative to
the equilibrium (5.7) ``x~ = [x1 - x_inf, x2, x3 - x_inf, x4 (, x5)]``, two
cells split by ``x3~ = xc - x_inf``:

    cell 1 (no contact, x3~ <= xc - x_inf):  x~' = A1 x~ + a1
    cell 2 (contact,    x3~ >= xc - x_inf):  x~' = A2 x~ + a2

    A1 = A - B Kc [K, D, 0, 0]           (P, 5.8)
    A2 = A - B Kc [K, D, k, 0]
    a1 = B Kc K (xr - x_inf),   a2 = B Kc (K (xr - x_inf) + k (xc - x_inf)) = 0

and for PI (5.9) the fifth column ``B Kc / Ti``, the fifth row ``[-K, -D, 0, 0, 0]``
(cell 1) or ``[-K, -D, -k, 0, 0]`` (cell 2) and ``a1[4] = K (xr - x_inf)``.  This
is the analysis model of the thesis: the velocity is the true velocity (no
derivative filter) and the contact force does not act on the plant.  The code
follows PWLTOOL's ``pwl_analysis`` (Appendix B.3) line by line.

References
----------
Henriksson 2000, eqs. (5.1)-(5.9) and Appendix B.3 (``pwl_analysis``).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from .._core import validate as v
from .._core.errors import ParameterError
from ._pwa import ORIGIN_RTOL, PiecewiseAffineSystem

__all__ = ["impedance_pwa", "contact_equilibrium"]


def contact_equilibrium(K: float, k: float, xc: float, xr: float) -> float:
    """Rest position x_inf of impedance control against the spring, eqs. (5.5)-(5.6).

    ``x_inf = (K xr + k xc) / (K + k)`` when the reference lies behind the
    surface (``xr > xc``); otherwise the joint rests in free space at ``xr``,
    where (5.6) does not apply.
    """
    return (K * xr + k * xc) / (K + k) if xr > xc else xr


def integral_time(controller: str, Ti: Any) -> float | None:
    """Ti checked against the controller: > 0 for 'pi'; None (or inf) for 'p'."""
    if controller == "pi":
        if Ti is None:
            raise ParameterError("Ti = None: expected an integral time > 0 for controller 'pi'")
        return v.positive("Ti", Ti)
    if Ti is not None and not (isinstance(Ti, float) and math.isinf(Ti) and Ti > 0):
        raise ParameterError(f"Ti = {Ti!r}: expected None (or inf) for controller 'p'")
    return Ti


def _plant(model: Any) -> tuple[np.ndarray, np.ndarray]:
    try:
        A, B = np.asarray(model.A, dtype=float), np.asarray(model.B, dtype=float).reshape(-1)
    except (AttributeError, TypeError, ValueError):
        raise ParameterError(f"model = {model!r}: expected a joint model with A (4x4) and B (4)") from None
    if A.shape != (4, 4) or B.shape != (4,) or not (np.all(np.isfinite(A)) and np.all(np.isfinite(B))):
        raise ParameterError(f"model: A {A.shape}, B {B.shape}: expected a finite two-mass joint "
                             "(A 4x4, B of length 4, states phi1, w1, phi2, w2)")
    return A, B


def impedance_pwa(model: Any, *, controller: str, Kc: float, K: float, D: float, k: float,
                  xc: float, xr: float, Ti: float | None = None) -> PiecewiseAffineSystem:
    """Closed loop of P or PI impedance control with the contact spring, eqs. (5.8)/(5.9).

    Parameters
    ----------
    model : TwoMassJoint
        The plant (A, B of eq. (4.3); the thesis uses :func:`~forcekit.models.irb2000_joint1`).
    controller : {'p', 'pi'}
        P control (5.3) gives 4 states, PI control (5.4) a fifth: the integral
        of the impedance output.
    Kc : float
        Regulator gain (Nm/N), > 0.
    K, D : float
        Desired stiffness (N/rad, > 0) and damping (N s/rad, >= 0) of (5.2).
    k : float
        Contact stiffness (N/rad, > 0), eq. (5.1).
    xc, xr : float
        Surface and reference positions (rad).
    Ti : float
        Integral time (s, > 0); required for 'pi', not allowed for 'p'.

    Returns
    -------
    PiecewiseAffineSystem
        Cells ``"no contact"`` (thesis cell 1) and ``"contact"`` (cell 2), split
        by the hyperplane ``x3~ - (xc - x_inf) = 0``, in the states (5.7).  The
        equilibrium is the origin: the cell that contains it has a = 0 exactly.

    References
    ----------
    Henriksson 2000, eqs. (5.5)-(5.9) and Appendix B.3 (``pwl_analysis``).
    """
    A, b = _plant(model)
    if controller not in ("p", "pi"):
        raise ParameterError(f"controller = {controller!r}: expected 'p' or 'pi'")
    Kc = v.positive("Kc", Kc)
    K = v.positive("K", K)
    D = v.nonnegative("D", D)
    k = v.positive("k", k)
    xc, xr = v.real("xc", xc), v.real("xr", xr)
    Ti = integral_time(controller, Ti)
    x_inf = contact_equilibrium(K, k, xc, xr)
    bK = b * Kc                                   # B*Kc as in Appendix B.3
    n = 4 if controller == "p" else 5
    A1 = np.zeros((n, n))
    A1[:4, :4] = A
    A1[:4, 0] -= bK * K                           # A1(2,1) = A1(2,1) - 700*Kc*K
    A1[:4, 1] -= bK * D                           # A1(2,2) = A1(2,2) - 700*Kc*D
    a1 = np.zeros(n)
    a1[:4] = bK * K * (xr - x_inf)                # a1 = B*Kc*K*(xr - xinf)
    if controller == "pi":
        A1[:4, 4] = bK / Ti                       # A1(2,5) = 700*Kc/Ti
        A1[4, :2] = (-K, -D)
        a1[4] = K * (xr - x_inf)
    A2 = A1.copy()
    A2[:4, 2] -= bK * k                           # A2(2,3) = A2(2,3) - 700*Kc*k
    if controller == "pi":
        A2[4, 2] = -k                             # A2(5,3) = -k
    # a2 = B Kc (K (xr - x_inf) + k (xc - x_inf)) (+ the same in row 5): zero by (5.6)
    # when in contact; in free space (xr <= xc) a1 = 0 instead.
    if xr > xc:
        a2 = np.zeros(n)
    else:
        a2 = a1.copy()
        a2[:4] += bK * k * (xc - x_inf)
        if controller == "pi":
            a2[4] += k * (xc - x_inf)
    offset = xc - x_inf
    if abs(offset) <= ORIGIN_RTOL:
        # The equilibrium lies on the surface to within the partition's tolerance, so both
        # cells contain it and both must have a = 0: drop the rounding-level remainders.
        offset = 0.0
        a1[:] = 0.0
        a2[:] = 0.0
    H = np.zeros((1, n + 1))
    H[0, 2], H[0, n] = 1.0, -offset              # addhp([C -(xc-xinf)]), C = e3
    names = ("x1-x_inf", "x2", "x3-x_inf", "x4") + (("x5",) if n == 5 else ())
    law = "P" if controller == "p" else f"PI (Ti = {Ti:g})"
    eq = "(5.8)" if controller == "p" else "(5.9)"
    desc = (f"impedance control, {law}, Kc = {Kc:g}, K = {K:g}, D = {D:g}, contact k = {k:g}, "
            f"xc = {xc:g}, xr = {xr:g}; states relative to x_inf = {x_inf:g} "
            f"(Henriksson 2000, eq. {eq})")
    return PiecewiseAffineSystem.from_hyperplanes(
        H, {(-1,): (A1, a1), (1,): (A2, a2)}, state_names=names, description=desc,
        labels={(-1,): "no contact", (1,): "contact"})
