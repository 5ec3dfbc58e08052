"""Observer impedance control with integral action and the contact spring as a PWA system.

The continuous closed loop of :class:`~forcekit.control.ObserverIntegralImpedanceController`:
plant (4.7) with the contact force on the arm through the lever arm g, the
observer of the joint augmented with a constant load torque d on the arm
(designed gain ``Ko = [Ko_x (4), Ko_d]``), the law
``u = -L (xhat - x_ref) - c F + N dhat`` and the one-sided spring (5.1).  In
absolute coordinates ``z = [x (4), xhat (4), dhat]`` the loop is linear in z
and the measured force F::

    z' = A_free z + b F + a_ref,     x3 = h z,     F = s k (h z - xc)

    A_free = [[A,       -B L,                 B N     ],
              [Ko_x C,  A - Ko_x C - B L,     Bl + B N],
              [Ko_d C,  -Ko_d C,              0       ]]
    b      = [g Bl - c B,  g_o Bl - c B,  0]         (the contact force's input)
    h      = e3 (the arm position row),  a_ref = [B (l1 + l3) xr, B (l1 + l3) xr, 0]

with ``s = 0`` (free) or 1 (contact) and g_o the lever arm the observer takes
the measured force in through (0: all of the load is left to the load state).
So the cells are ``M_s = A_free + s k b h^T``, ``m_s = a_ref - s k xc b``:
affine in k, the structure a certificate over a stiffness range or against a
class of environments (contact velocity in, force out through b and h) uses;
:func:`integral_impedance_loop` returns these matrices as a value.  In the
free cell the eigenvalues are those of A - B L and of the observer (the
separation principle); the stationary point of the contact cell is the
designed one, (5.5)-(5.6) with K = (l1 + l3)/c, for every lever arm g.

References
----------
Henriksson 2000, eqs. (4.7), (5.1), (5.5)-(5.6), (6.3), (6.8), sec. 6.3.
C. D. Johnson, "Accommodation of external disturbances in linear regulator
and servomechanism problems", IEEE TAC 16(6), 1971 (the disturbance state).
M. Johansson, *Piecewise linear control systems*, PhD thesis, Lund 1999, ch. 4
(the PWA form and its certificates).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .._core import validate as v
from .._core.errors import ParameterError
from ._pwa import PiecewiseAffineSystem

__all__ = ["IntegralContactLoop", "integral_impedance_loop", "observer_integral_impedance_pwa"]

STATE_NAMES = ("x1", "x2", "x3", "x4", "xhat1", "xhat2", "xhat3", "xhat4", "dhat")


@dataclass(frozen=True, eq=False)
class IntegralContactLoop:
    """The loop of the integral-action law as free dynamics plus the contact force's input.

    ``z' = A_free z + force_input F + reference_offset``, ``x3 = position_row z``;
    the spring closes it with ``F = k (x3 - xc)`` in contact.  Absolute
    coordinates, states :data:`STATE_NAMES` (plant, estimate, load estimate).

    Attributes
    ----------
    A_free : ndarray (9, 9)
        The loop without contact (F = 0).
    force_input : ndarray (9,)
        b: where the contact force F (N) enters (plant through g, law through c).
    position_row : ndarray (9,)
        h: the arm position x3 (the spring's argument).
    reference_offset : ndarray (9,)
        The constant term of the reference xr.
    lever_arm, observer_lever_arm, force_scaling, load_gain : float
        g, g_o, c and N the matrices were built with.
    """

    A_free: np.ndarray
    force_input: np.ndarray
    position_row: np.ndarray
    reference_offset: np.ndarray
    lever_arm: float
    observer_lever_arm: float
    force_scaling: float
    load_gain: float

    def cell(self, k: float, xc: float, contact: bool) -> tuple[np.ndarray, np.ndarray]:
        """``(M, m)`` of ``z' = M z + m`` in the free (``contact=False``) or contact cell."""
        s = 1.0 if contact else 0.0
        M = self.A_free + s * k * np.outer(self.force_input, self.position_row)
        m = self.reference_offset - s * k * xc * self.force_input
        return M, m


def integral_impedance_loop(model, feedback, observer, *, xr: float, force_scaling: float | None = None,
                            lever_arm: float = 0.0,
                            observer_lever_arm: float | None = None) -> IntegralContactLoop:
    """The matrices of the continuous loop of the integral-action law (see the module notes).

    Parameters
    ----------
    model : TwoMassJoint
        The plant.
    feedback : StateFeedbackDesign
        L and the default force scaling c.
    observer : LoadObserverDesign
        The augmented observer; its continuous gain Ko (5,) is used.
    xr : float
        Reference position (rad).
    force_scaling : float, optional
        c (Nm/N); default ``feedback.c``.
    lever_arm : float
        g (m): the torque the contact force puts on the arm per newton.  Default 0,
        the analysis model of (5.8)-(5.9), as :func:`observer_impedance_pwa`.
    observer_lever_arm : float, optional
        g_o (m), the lever arm the observer takes the measured force in through;
        default ``observer.lever_arm``.

    Returns
    -------
    IntegralContactLoop
    """
    from ..control import LoadObserverDesign, load_compensation

    A, B, C = (np.asarray(a, float) for a in (model.A, model.B, model.C))
    Bl = np.asarray(model.B_load, float)
    if A.shape != (4, 4):
        raise ParameterError(f"model.A has shape {A.shape}: expected the two-mass layout (4, 4)")
    if not isinstance(observer, LoadObserverDesign):
        raise ParameterError(f"observer = {observer!r}: expected a LoadObserverDesign "
                             "(forcekit.control.load_observer)")
    L, Ko = np.asarray(feedback.L, float), np.asarray(observer.Ko, float)
    Kx, Kd = Ko[:4], float(Ko[4])
    xr = v.real("xr", xr)
    c = feedback.c if force_scaling is None else v.nonnegative("force_scaling", force_scaling)
    g = v.nonnegative("lever_arm", lever_arm)
    g_o = observer.lever_arm if observer_lever_arm is None else v.nonnegative("observer_lever_arm",
                                                                               observer_lever_arm)
    N = load_compensation(feedback, observer.load_column)
    C = C.reshape(-1)
    M = np.zeros((9, 9))
    M[:4, :4] = A
    M[:4, 4:8] = -np.outer(B, L)
    M[:4, 8] = B * N
    M[4:8, :4] = np.outer(Kx, C)
    M[4:8, 4:8] = A - np.outer(Kx, C) - np.outer(B, L)
    M[4:8, 8] = np.asarray(observer.load_column, float) + B * N
    M[8, :4] = Kd * C
    M[8, 4:8] = -Kd * C
    b = np.concatenate([g * Bl - c * B, g_o * Bl - c * B, [0.0]])
    h = np.zeros(9)
    h[2] = 1.0
    servo = L[0] + L[2]
    offset = np.concatenate([B * servo * xr, B * servo * xr, [0.0]])
    return IntegralContactLoop(A_free=v.frozen(M), force_input=v.frozen(b), position_row=v.frozen(h),
                               reference_offset=v.frozen(offset), lever_arm=g, observer_lever_arm=g_o,
                               force_scaling=float(c), load_gain=N)


def observer_integral_impedance_pwa(model, feedback, observer, *, k: float, xc: float, xr: float,
                                    force_scaling: float | None = None, lever_arm: float = 0.0,
                                    observer_lever_arm: float | None = None) -> PiecewiseAffineSystem:
    """Build the loop of the integral-action law with contact as a PWA system.

    The structure (free matrix ``A_free``, the contact force's input ``b``,
    the position row ``h = e3``) is the one of :func:`integral_impedance_loop`;
    the cells are ``M_s = A_free + s k b h^T``, shifted to the stationary point.

    Parameters
    ----------
    model, feedback, observer, xr, force_scaling, lever_arm, observer_lever_arm
        As for :func:`integral_impedance_loop`.
    k, xc : float
        Contact stiffness (N/rad) and surface position (rad).

    Returns
    -------
    PiecewiseAffineSystem
        States [x1~, x2, x3~, x4, xhat1~, xhat2~, xhat3~, xhat4~, dhat~] relative
        to the stationary point; cells "no contact" (x3 <= xc) and "contact".

    Raises
    ------
    ParameterError
        A model or observer of the wrong kind, or a loop without a unique
        stationary point.
    """
    k = v.positive("k", k)
    xc = v.real("xc", xc)
    loop = integral_impedance_loop(model, feedback, observer, xr=xr, force_scaling=force_scaling,
                                   lever_arm=lever_arm, observer_lever_arm=observer_lever_arm)
    (M0, m0), (M1, m1) = loop.cell(k, xc, False), loop.cell(k, xc, True)
    try:
        z = np.linalg.solve(M1, -m1)
        in_contact = bool(z[2] > xc)
        if not in_contact:
            z = np.linalg.solve(M0, -m0)
    except np.linalg.LinAlgError:
        raise ParameterError("the integral-action loop has no unique stationary point") from None
    # the cell holding the stationary point has no offset (exactly, not up to rounding)
    a0 = np.zeros(9) if not in_contact else M0 @ z + m0
    a1 = np.zeros(9) if in_contact else M1 @ z + m1
    H = np.zeros((1, 10))
    H[0, 2], H[0, 9] = 1.0, -(xc - z[2])
    names = ("x1~", "x2", "x3~", "x4", "xhat1~", "xhat2~", "xhat3~", "xhat4~", "dhat~")
    desc = (f"observer impedance control with a load-torque state (integral action), "
            f"K = {feedback.K:g}, D = {feedback.D:g}, R = {feedback.R:g}, c = {loop.force_scaling:g}, "
            f"N = {loop.load_gain:g}, contact k = {k:g}, xc = {xc:g}, xr = {xr:g}, lever arm "
            f"{loop.lever_arm:g} (observer {loop.observer_lever_arm:g}); states relative to x3 = {z[2]:g}")
    return PiecewiseAffineSystem.from_hyperplanes(
        H, {(-1,): (M0, a0), (1,): (M1, a1)}, state_names=names, description=desc,
        labels={(-1,): "no contact", (1,): "contact"})
