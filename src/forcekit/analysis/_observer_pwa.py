"""The observer-based impedance loop with the contact spring as a piecewise affine system.

The continuous closed loop of chapter 6: plant (4.7), full-order observer (6.3)
with its designed gain Ko, law (6.8) ``u = -L (xhat - x_ref) - c F`` and the
one-sided spring (5.1).  With z = [x, xhat] relative to the stationary point,
two cells split by the hyperplane ``x3 = xc``::

    z' = M_m z + m_m,   F = s_m k (x3 - xc),  s_0 = 0 (free), s_1 = 1 (contact)

    M_m = [[A + s k (g Bl - c B) e3^T,       -B L             ],
           [Ko C + s k (g_o Bl - c B) e3^T,  A - Ko C - B L   ]]

with g the lever through which the force loads the arm (0: the analysis model
of (5.8)/(5.9)) and g_o the one the observer assumes (0: the thesis' observer).

References
----------
Henriksson 2000, eqs. (6.3), (6.8), (5.1); sec. 6.3 (Fig 6.1).
"""

from __future__ import annotations

import numpy as np

from .._core import validate as v
from .._core.deprecation import renamed_keyword
from .._core.errors import ParameterError
from ._pwa import PiecewiseAffineSystem

__all__ = ["observer_impedance_pwa"]


def observer_impedance_pwa(model, feedback, observer, *, k: float, xc: float, xr: float,
                           force_scaling: float | None = None, lever_arm: float = 0.0,
                           observer_lever_arm: float | None = None, load_gain: float | None = None,
                           observer_load_gain: float | None = None) -> PiecewiseAffineSystem:
    """Build the observer-based impedance loop (6.8) with contact as a PWA system.

    Parameters
    ----------
    model : TwoMassJoint
        The plant.
    feedback : StateFeedbackDesign
        L and the default force scaling c.
    observer : ObserverDesign
        Its continuous gain Ko (the design of (6.3)).
    k, xc, xr : float
        Contact stiffness (N/rad), surface and reference positions (rad).
    force_scaling : float, optional
        c (Nm/N); default ``feedback.c``; 0 gives compliance control (6.9).
    lever_arm : float
        Lever arm of the contact (m, motor side): torque on the arm per newton of
        contact force.  Default 0, the analysis model of (5.8)-(5.9), in which the
        contact acts through the controller only (a measuring-only contact).
    observer_lever_arm : float, optional
        The lever arm the observer assumes; default ``observer.lever_arm``.
    load_gain, observer_load_gain : float, optional
        Deprecated names of ``lever_arm`` and ``observer_lever_arm``.

    Returns
    -------
    PiecewiseAffineSystem
        States [x1, x2, x3, x4, xhat1..xhat4] relative to the stationary point;
        cell "no contact" and cell "contact".
    """
    A, B, C = (np.asarray(a, float) for a in (model.A, model.B, model.C))
    Bl = np.asarray(model.B_load, float)
    if A.shape != (4, 4):
        raise ParameterError(f"model.A has shape {A.shape}: expected the two-mass layout (4, 4)")
    L, Ko = np.asarray(feedback.L, float), np.asarray(observer.Ko, float)
    k = v.positive("k", k)
    xc, xr = v.real("xc", xc), v.real("xr", xr)
    c = feedback.c if force_scaling is None else v.nonnegative("force_scaling", force_scaling)
    g = v.nonnegative("lever_arm", renamed_keyword("observer_impedance_pwa", "lever_arm", lever_arm,
                                                   "load_gain", load_gain, new_default=0.0))
    g_o = renamed_keyword("observer_impedance_pwa", "observer_lever_arm", observer_lever_arm,
                          "observer_load_gain", observer_load_gain, new_default=None)
    g_o = observer.lever_arm if g_o is None else v.nonnegative("observer_lever_arm", g_o)
    e3 = np.array([0.0, 0.0, 1.0, 0.0])
    servo = L[0] + L[2]

    def cell(s):
        M = np.zeros((8, 8))
        M[:4, :4] = A + s * k * np.outer(g * Bl - c * B, e3)
        M[:4, 4:] = -np.outer(B, L)
        M[4:, :4] = np.outer(Ko, C) + s * k * np.outer(g_o * Bl - c * B, e3)
        M[4:, 4:] = A - np.outer(Ko, C) - np.outer(B, L)
        m = np.concatenate([B * servo * xr - s * k * xc * (g * Bl - c * B),
                            B * servo * xr - s * k * xc * (g_o * Bl - c * B)])
        return M, m

    (M0, m0), (M1, m1) = cell(0.0), cell(1.0)
    try:
        z = np.linalg.solve(M1, -m1)
        in_contact = bool(z[2] > xc)
        if not in_contact:
            z = np.linalg.solve(M0, -m0)
    except np.linalg.LinAlgError:
        raise ParameterError("the observer-based loop has no unique stationary point") from None
    # the cell holding the stationary point has no offset (exactly, not up to rounding)
    a0 = np.zeros(8) if not in_contact else M0 @ z + m0
    a1 = np.zeros(8) if in_contact else M1 @ z + m1
    H = np.zeros((1, 9))
    H[0, 2], H[0, 8] = 1.0, -(xc - z[2])
    names = ("x1~", "x2", "x3~", "x4", "xhat1~", "xhat2~", "xhat3~", "xhat4~")
    desc = (f"observer-based impedance control (6.8), K = {feedback.K:g}, D = {feedback.D:g}, "
            f"R = {feedback.R:g}, c = {c:g}, contact k = {k:g}, xc = {xc:g}, xr = {xr:g}, "
            f"load gain {g:g} (observer {g_o:g}); states relative to x3 = {z[2]:g}")
    return PiecewiseAffineSystem.from_hyperplanes(
        H, {(-1,): (M0, a0), (1,): (M1, a1)}, state_names=names, description=desc,
        labels={(-1,): "no contact", (1,): "contact"})
