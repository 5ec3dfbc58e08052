"""Stationary points of the observer-based loops, from the linear closed-loop model.

At rest the plant, the observer (6.3) and the law (6.8)-(6.10) are linear
equations in the state x, the estimate xhat and the torque u (and, for direct
force control, the position reference r the force integrator settles at).  The
exact discrete implementations keep these equilibria, so the simulation must
end where this says.

References
----------
Henriksson 2000, eqs. (6.3), (6.8)-(6.10); (5.5)-(5.6) for the nominal values
this generalises (they assume the contact force does not act on the plant).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .._core import validate as v
from .._core.deprecation import renamed_keyword
from .._core.errors import ParameterError
from ..models import IRB2000_LEVER_ARM

__all__ = ["LoopEquilibrium", "observer_loop_equilibrium"]


@dataclass(frozen=True)
class LoopEquilibrium:
    """Where an observer-based loop comes to rest.

    Attributes
    ----------
    x, xhat : ndarray (4,)
        Plant state and observer estimate.
    u : float
        Torque (Nm).
    force : float
        Force at the end effector, contact plus external (N).
    reference : float
        Position reference r of the inner loop (direct force control) or the
        position reference of the law (rad).
    in_contact : bool
        Whether the solution lies in the contact cell it was solved for.
    """

    x: np.ndarray
    xhat: np.ndarray
    u: float
    force: float
    reference: float
    in_contact: bool


def observer_loop_equilibrium(model, controller, *, reference: float,
                              lever_arm: float = IRB2000_LEVER_ARM,
                              k: float | None = None, xc: float | None = None,
                              external_force: float = 0.0,
                              load_gain: float | None = None) -> LoopEquilibrium:
    """Solve the stationary point of an observer-based loop.

    Parameters
    ----------
    model : TwoMassJoint
        The plant (``A``, ``B``, ``B_load``).
    controller : ObserverImpedanceController, ObserverComplianceController or ObserverDirectForceController
        The law (its feedback, observer and force scaling).
    reference : float
        Position reference xr (rad), or the force reference (N) for direct force control.
    lever_arm : float
        Lever arm of the contact (m, motor side): the end-effector force F puts
        the torque ``lever_arm * F`` on the arm, as
        :attr:`ContactSpring.lever_arm <forcekit.models.ContactSpring.lever_arm>`
        (with the same default, the IRB2000 estimate 0.006 m); 0 for a
        measuring-only contact, the analysis model of (5.8)-(5.9).
    load_gain : float, optional
        Deprecated name of ``lever_arm``.
    k, xc : float, optional
        Contact stiffness (N/rad) and surface position (rad); None for no surface.
    external_force : float
        Constant external force, positive like the contact force (N).

    Returns
    -------
    LoopEquilibrium
    """
    lever_arm = v.nonnegative("lever_arm", renamed_keyword(
        "observer_loop_equilibrium", "lever_arm", lever_arm, "load_gain", load_gain,
        new_default=IRB2000_LEVER_ARM))
    A, B, Bl = (np.asarray(a, float) for a in (model.A, model.B, model.B_load))
    C = np.asarray(model.C, float)
    if not callable(getattr(controller, "stationary_form", None)):
        raise ParameterError(f"controller = {type(controller).__name__}: expected an observer-based law")
    form = controller.stationary_form()
    L = form.L
    contact = k is not None
    if contact and xc is None:
        raise ParameterError("k is given but xc is None: expected the surface position too")
    kk = float(k) if contact else 0.0
    e3 = np.array([0.0, 0.0, 1.0, 0.0])
    # unknowns z = [x (4), xhat (4), u, r]; force F = kk (x3 - xc) + F_ext
    n = 10
    M, b = np.zeros((n, n)), np.zeros(n)
    # plant: A x + B u + g Bl F = 0
    M[0:4, 0:4] = A + lever_arm * kk * np.outer(Bl, e3)
    M[0:4, 8] = B
    b[0:4] = -lever_arm * Bl * (external_force - kk * (xc if contact else 0.0))
    f_x3, f_0 = kk, external_force - kk * (xc if contact else 0.0)  # F = f_x3 x3 + f_0
    # the implemented observer at rest (current estimator on the sampled plant):
    # xhat = (I - Kc C)(Phi xhat + Gu u + Gf F) + Kc C x
    ob = form.observer
    IKC = np.eye(4) - np.outer(ob.Kc, C)
    M[4:8, 0:4] = -np.outer(ob.Kc, C) - f_x3 * np.outer(IKC @ ob.Gf, e3)
    M[4:8, 4:8] = np.eye(4) - IKC @ ob.Phi
    M[4:8, 8] = -IKC @ ob.Gu
    b[4:8] = IKC @ ob.Gf * f_0
    if form.holds_force:
        # u = -L xhat + lr r, and the force integrator holds F = F_ref
        M[8, 4:8], M[8, 8], M[8, 9] = L, 1.0, -form.reference_gain
        M[9, 2], b[9] = f_x3, reference - f_0
        if not contact:
            raise ParameterError("direct force control has no rest point without a surface (k, xc)")
    else:
        c = form.force_scaling
        # u = -L (xhat - [r, 0, r, 0]) - c F, with r = reference
        M[8, 4:8], M[8, 8] = L, 1.0
        M[8, 2] += c * f_x3
        M[8, 9] = -form.reference_gain
        b[8] = -c * f_0
        M[9, 9], b[9] = 1.0, reference
    try:
        z = np.linalg.solve(M, b)
    except np.linalg.LinAlgError:
        raise ParameterError("the closed loop has no unique rest point (singular equations)") from None
    x, xhat, u, r = z[0:4], z[4:8], float(z[8]), float(z[9])
    force = f_x3 * x[2] + f_0
    return LoopEquilibrium(x=x, xhat=xhat, u=u, force=float(force), reference=r,
                           in_contact=bool(contact and x[2] > xc))
