"""The continuous closed loop of any built-in law with the two-mass joint and the contact.

Every built-in law is, while nothing saturates, a linear controller reading the
measured motor position ``y = C x``, the measured force F, its (constant)
reference and, with ``velocity='true'``, the true motor velocity ``w1``::

    s' = S_s s + S_x x + S_F F + S_1,      u = U_s s + U_x x + U_F F + U_1

Closed around the joint (4.7) ``x' = A x + B u + g B_load F`` (g the lever arm;
0 for the thesis' analysis model, in which the force is only measured) this is
the :class:`~forcekit.analysis.ContactLoop` ``z' = M z + m + f F`` with
``z = [x, s]``::

    M = [[A + B U_x, B U_s], [S_x, S_s]],   m = [B U_1, S_1],   f = [B U_F + g B_load, S_F]

The laws' continuous models (their kernels, :mod:`forcekit.control.kernels`,
implement these sampled at Ts):

* :class:`~forcekit.control.ImpedanceController`, (5.2)-(5.4):
  ``yi = K (xr - y) + D de - F``, ``u = Kc (yi + x5 / Ti)``, ``x5' = yi`` (PI);
  ``de = -w1`` (``velocity='true'``, the analysis model (5.8)-(5.9)) or the
  filtered derivative ``s/(Tf s + 1)`` of ``xr - y``: ``xf' = (xr - y - xf)/Tf``,
  ``de = (xr - y - xf)/Tf`` (``velocity='derivative'``; xf is a loop state).
* :class:`~forcekit.control.ComplianceController` (sec. 2.1):
  ``u = K (xr - y) - D w``, w the true or the filtered-derivative velocity
  (``xf' = (y - xf)/Tf``, ``w = (y - xf)/Tf``); the force enters only through
  the lever arm.
* :class:`~forcekit.control.DirectForceController` (sec. 2.3, Fig 2.1):
  ``q_ref = q0 + Kf (Fr - F) + I``, ``I' = (Kf/Tif)(Fr - F)``,
  ``u = Kp (q_ref - y) - Kd w``.
* The observer laws (6.8)-(6.10) with the continuous observer (6.3) of their
  design, ``xhat' = A xhat + B u + Ko (y - C xhat) + g_o B_load F`` (g_o the
  observer's lever arm; its sampled current estimator places exp(p Ts) for the
  poles p of A - Ko C, so the two converge as Ts -> 0):
  ``u = -L (xhat - [xr, 0, xr, 0]) - c F`` (impedance, c = 0 compliance) and
  ``u = -L xhat + lr (r0 + Kf (Fr - F) + I)``, ``I' = (Kf/Tif)(Fr - F)``
  (direct force).

Torque saturation, the force laws' position-reference limits and their
anti-windup, the reference prefilter (the reference is taken as settled) and
the impedance law's switch time (the loop is the one after the switch, its
bumpless offset decayed) are not part of the linear loop.

References
----------
Henriksson 2000, ch. 2 (Fig 2.1), eqs. (5.1)-(5.9), (6.1)-(6.3), (6.8)-(6.10);
Appendix C.  G. F. Franklin, J. D. Powell and M. Workman, *Digital Control of
Dynamic Systems*, 3rd ed., Addison-Wesley 1998, sec. 8.2.2 (the current
estimator the observer laws implement).  K. J. Astrom and T. Hagglund,
*Advanced PID Control*, ISA 2006, sec. 3.3 (the filtered derivative).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from .._core import validate as v
from .._core.errors import ParameterError
from ..control import (
    ObserverIntegralImpedanceController,
    ComplianceController,
    DirectForceController,
    ImpedanceController,
    ObserverComplianceController,
    ObserverDirectForceController,
    ObserverImpedanceController,
    kernel_entry,
)
from ._contact_loop import ContactLoop
from ._integral_pwa import integral_impedance_loop

__all__ = ["contact_loop"]

_NOT_LINEAR = ("torque saturation, position-reference limits, the reference prefilter and switch "
               "times are not part of this linear loop")


@dataclass(frozen=True, eq=False)
class _ForceHoldingLoop(ContactLoop):
    """A loop with an integrator of the force error: it has no rest point in free space.

    At rest the integrator holds ``F = force_reference``, so the loop rests in
    contact (``z_p = xc + Fr / k``) for every k when ``Fr > 0``, and nowhere
    otherwise (the integrator drives the arm away, or any position is at rest).
    """

    force_reference: float = 0.0

    def free_equilibrium(self) -> np.ndarray:
        raise ParameterError(f"{self.description}: the force integrator has no rest point in free space "
                             "(it drives the arm towards the surface)")

    def rests_in_contact(self) -> bool:
        if not self.force_reference > 0:
            raise ParameterError(f"force reference = {self.force_reference:g} N: expected > 0 for a loop "
                                 "whose integrator holds the force (with <= 0 it has no rest point)")
        return True


class _Law:
    """A linear controller ``s' = S a``, ``u = U a``, affine rows over ``a = [s, x (4), F, 1]``.

    s are the law's states (named), x the plant state, F the measured force.
    """

    def __init__(self, names: tuple[str, ...]):
        self.names = names
        self.nc = len(names)
        self.S = np.zeros((self.nc, self.nc + 6))
        self.U = np.zeros(self.nc + 6)

    def row(self, *, state: str | None = None, x: np.ndarray | None = None, force: float = 0.0,
            constant: float = 0.0) -> np.ndarray:
        """The affine row ``s[state] + x . a_x + force F + constant``."""
        r = np.zeros(self.nc + 6)
        if state is not None:
            r[self.names.index(state)] = 1.0
        if x is not None:
            r[self.nc:self.nc + 4] = x
        r[self.nc + 4], r[self.nc + 5] = force, constant
        return r

    def rate(self, name: str) -> np.ndarray:
        """The row of ``s[name]'`` (a view: assign or add to it)."""
        return self.S[self.names.index(name)]

    def filtered_derivative(self, law: Any, signal: np.ndarray) -> np.ndarray:
        """The filtered derivative s/(Tf s + 1) of an affine signal e, with its state xf.

        ``xf' = (e - xf)/Tf`` and the output ``(e - xf)/Tf``, as the kernels'
        filter (:mod:`forcekit.control.kernels`) in continuous time.
        """
        out = (signal - self.row(state="derivative_filter")) / law.derivative_time_constant
        self.rate("derivative_filter")[:] = out
        return out

    def motor_velocity(self, law: Any, C: np.ndarray) -> np.ndarray:
        """w1 (``velocity='true'``) or the filtered derivative of the measured position y = C x."""
        if law.velocity == "true":
            return self.row(x=np.array([0.0, 1.0, 0.0, 0.0]))
        if "derivative_filter" not in self.names:      # a filter with no gain is left out
            return self.row()
        return self.filtered_derivative(law, self.row(x=C))


def _joint(model: Any) -> tuple[np.ndarray, ...]:
    try:
        A, B, C, Bl = (np.asarray(getattr(model, a), dtype=float) for a in ("A", "B", "C", "B_load"))
        B, C, Bl = B.reshape(-1), C.reshape(-1), Bl.reshape(-1)
    except (AttributeError, TypeError, ValueError):
        raise ParameterError(f"model = {model!r}: expected a two-mass joint with A (4x4), B, C and "
                             "B_load (4)") from None
    if A.shape != (4, 4) or any(a.shape != (4,) for a in (B, C, Bl)) or not all(
            np.all(np.isfinite(a)) for a in (A, B, C, Bl)):
        raise ParameterError(f"model: A {A.shape}, B {B.shape}, C {C.shape}, B_load {Bl.shape}: expected a "
                             "finite two-mass joint (states phi1, w1, phi2, w2)")
    return A, B, C, Bl


def _filter_names(law: Any, gain: float) -> tuple[str, ...]:
    # a filter whose output has no gain influences nothing: left out, as the exported law leaves it
    return ("derivative_filter",) if law.velocity == "derivative" and gain != 0 else ()


def _velocity_text(law: Any) -> str:
    if law.velocity == "true":
        return "true velocity"
    return f"filtered derivative (Tf = {law.derivative_time_constant:g})"


def _impedance(law: ImpedanceController, C, reference: float, **_: Any) -> tuple[_Law, str]:
    ctl = _Law((("x5",) if law.is_pi else ()) + _filter_names(law, law.D))
    error = ctl.row(x=-C, constant=reference)                       # xr - y
    if law.velocity == "true":
        de = ctl.row(x=np.array([0.0, -1.0, 0.0, 0.0]))             # -w1, as (5.8)-(5.9)
    elif law.D != 0:
        de = ctl.filtered_derivative(law, error)
    else:
        de = ctl.row()
    yi = law.K * error + law.D * de + ctl.row(force=-1.0)            # (5.2)
    ctl.U[:] = law.Kc * yi
    if law.is_pi:
        ctl.rate("x5")[:] = yi                                      # x5' = yi, u += Kc x5 / Ti  (5.4)
        ctl.U += (law.Kc / law.Ti) * ctl.row(state="x5")
    form = f"PI (5.4), Ti = {law.Ti:g}" if law.is_pi else "P (5.3)"
    return ctl, (f"ImpedanceController, {form}, Kc = {law.Kc:g}, K = {law.K:g}, D = {law.D:g}, "
                 f"{_velocity_text(law)}, xr = {reference:g} rad")


def _compliance(law: ComplianceController, C, reference: float, **_: Any) -> tuple[_Law, str]:
    ctl = _Law(_filter_names(law, law.D))
    ctl.U[:] = law.K * ctl.row(x=-C, constant=reference) - law.D * ctl.motor_velocity(law, C)
    return ctl, (f"ComplianceController (sec. 2.1), K = {law.K:g}, D = {law.D:g}, {_velocity_text(law)}, "
                 f"xr = {reference:g} rad")


def _force_loop(ctl: _Law, law: Any, reference: float, start_position: float) -> np.ndarray:
    """The outer PI force loop's position reference ``q0 + Kf (Fr - F) + I``, ``I' = (Kf/Tif)(Fr - F)``."""
    force_error = ctl.row(force=-1.0, constant=reference)
    qref = law.force_gain * force_error + ctl.row(constant=start_position)
    if "force_integral" in ctl.names:
        ctl.rate("force_integral")[:] = (law.force_gain / law.force_integral_time) * force_error
        qref += ctl.row(state="force_integral")
    return qref


def _integral_names(law: Any) -> tuple[str, ...]:
    return ("force_integral",) if math.isfinite(law.force_integral_time) else ()


def _direct_force(law: DirectForceController, C, reference: float, start_position: float,
                  **_: Any) -> tuple[_Law, str]:
    ctl = _Law(_integral_names(law) + _filter_names(law, law.velocity_gain))
    qref = _force_loop(ctl, law, reference, start_position)
    ctl.U[:] = law.position_gain * (qref - ctl.row(x=C)) - law.velocity_gain * ctl.motor_velocity(law, C)
    return ctl, (f"DirectForceController (sec. 2.3), Kf = {law.force_gain:g}, Tif = "
                 f"{law.force_integral_time:g}, Kp = {law.position_gain:g}, Kd = {law.velocity_gain:g}, "
                 f"{_velocity_text(law)}, Fr = {reference:g} N, q0 = {start_position:g} rad")


def _observer(law: Any, A, B, C, Bl, reference: float, start_position: float,
              **_: Any) -> tuple[_Law, str]:
    force = isinstance(law, ObserverDirectForceController)
    ctl = _Law(("xhat1", "xhat2", "xhat3", "xhat4") + (_integral_names(law) if force else ()))
    L = np.asarray(law.feedback.L, float).reshape(-1)
    Ko = np.asarray(law.observer.Ko, float).reshape(-1)
    lxhat = np.zeros(ctl.nc + 6)
    lxhat[:4] = L                                                   # L xhat
    fb = law.feedback
    if force:
        # u = -L xhat + lr r, r = r0 + Kf (Fr - F) + I   (6.10)
        lr = law.reference_gain_value
        ctl.U[:] = -lxhat + lr * _force_loop(ctl, law, reference, start_position)
        desc = (f"ObserverDirectForceController (6.10), K = {fb.K:g}, D = {fb.D:g}, R = {fb.R:g}, "
                f"lr = {lr:g}, Kf = {law.force_gain:g}, Tif = {law.force_integral_time:g}, "
                f"Fr = {reference:g} N, r0 = {start_position:g} rad")
    else:
        # u = -L (xhat - [xr, 0, xr, 0]) - c F   (6.8); c = 0: compliance control (6.9)
        c = law.c if isinstance(law, ObserverImpedanceController) else 0.0
        ctl.U[:] = -lxhat + ctl.row(force=-c, constant=(L[0] + L[2]) * reference)
        eq = "(6.8)" if isinstance(law, ObserverImpedanceController) else "(6.9)"
        desc = (f"{type(law).__name__} {eq}, K = {fb.K:g}, D = {fb.D:g}, R = {fb.R:g}, c = {c:g}, "
                f"xr = {reference:g} rad")
    # xhat' = A xhat + B u + Ko (y - C xhat) + g_o B_load F   (6.3)
    xhat_rate = ctl.S[:4]
    xhat_rate[:, :4] = A - np.outer(Ko, C)
    xhat_rate += np.outer(B, ctl.U)
    xhat_rate += np.outer(Ko, ctl.row(x=C))
    xhat_rate += np.outer(law.observer.lever_arm * Bl, ctl.row(force=1.0))
    return ctl, (f"{desc}, observer (6.3) with poles {_poles_text(law.observer.poles)} and lever arm "
                 f"{law.observer.lever_arm:g}")


def _poles_text(poles: np.ndarray) -> str:
    radii = sorted({round(float(abs(p)), 3) for p in np.asarray(poles)})
    return "|p| = " + ", ".join(f"{r:g}" for r in radii)


_BUILDERS = {
    ImpedanceController: _impedance,
    ComplianceController: _compliance,
    DirectForceController: _direct_force,
    ObserverImpedanceController: _observer,
    ObserverComplianceController: _observer,
    ObserverDirectForceController: _observer,
}


def contact_loop(law: Any, model: Any, *, surface: float, reference: float, lever_arm: float = 0.0,
                 start_position: float = 0.0) -> ContactLoop:
    """The continuous closed loop of a built-in law with the joint and the one-sided contact.

    Parameters
    ----------
    law : Controller
        A built-in law: :class:`~forcekit.control.ImpedanceController` (P or
        PI, ``velocity`` 'true' or 'derivative'),
        :class:`~forcekit.control.ComplianceController`,
        :class:`~forcekit.control.DirectForceController` or one of the observer
        laws :class:`~forcekit.control.ObserverImpedanceController`,
        :class:`~forcekit.control.ObserverComplianceController`,
        :class:`~forcekit.control.ObserverDirectForceController`.  Its sample
        period plays no part: this is the law it implements, in continuous time.
    model : TwoMassJoint
        The plant (``A``, ``B``, ``C``, ``B_load``; states [phi1, w1, phi2, w2]).
    surface : float
        Surface position xc (rad): the contact ``F = k (phi2 - xc) + c w2`` acts
        while ``phi2 > xc``.
    reference : float
        The law's reference, in its ``reference_unit``: a position xr (rad) for
        the impedance and compliance laws, a force Fr (N) for the direct force
        laws.  Constant (a prefilter on it is taken as settled).
    lever_arm : float
        Lever arm of the contact (m, motor side).  0 (default) is the thesis'
        analysis model (5.8)-(5.9): the force is only measured.  With
        ``lever_arm > 0`` it also loads the arm through ``model.B_load``.  The
        observer laws' observer uses its own ``observer.lever_arm``.
    start_position : float
        q0 (r0): the motor position (rad) the direct force laws started from, to
        which their outer loop adds its position reference
        (``initial_state(position0, ...)``); the other laws have none and ignore it.

    Returns
    -------
    ContactLoop
        States ``[x1, x2, x3, x4, <law states>]`` (the plant, then the law's
        integrator, derivative filter or observer estimate); arm position
        index 2, arm velocity index 3.  Torque saturation, the position-reference
        limits, the reference prefilter and switch times are not part of it (its
        ``description`` says so).  A loop that integrates the force error has
        no rest point in free space: it rests in contact for ``reference > 0``
        (:meth:`ContactLoop.equilibrium`) and raises otherwise.

    Raises
    ------
    ParameterError
        A law that is not a built-in one (a user's kernel included: it has no
        model to read a continuous loop from), naming the laws supported; a
        model that is not the two-mass joint; a bad number.

    References
    ----------
    Henriksson 2000, eqs. (5.1)-(5.9), (6.3), (6.8)-(6.10), Fig 2.1.

    Examples
    --------
    >>> from forcekit.control import ImpedanceController
    >>> from forcekit.models import irb2000_joint1
    >>> law = ImpedanceController(K=5.0, D=1.0, Ti=2.0)          # PI, filtered derivative
    >>> loop = contact_loop(law, irb2000_joint1(), surface=7.0, reference=10.0)
    >>> loop.state_names
    ('x1', 'x2', 'x3', 'x4', 'x5', 'derivative_filter')
    >>> round(float(loop.equilibrium(5.0)[2]), 9)               # (5.6): (K xr + k xc)/(K + k)
    8.5
    """
    if type(law) is ObserverIntegralImpedanceController:
        return _integral_observer(law, model, surface=surface, reference=reference, lever_arm=lever_arm)
    builder = _BUILDERS.get(type(law))
    if builder is None:
        supported = ", ".join([c.__name__ for c in _BUILDERS] + ["ObserverIntegralImpedanceController"])
        entry = kernel_entry(law)
        why = (" (its kernel is a user's step(p, s, m) function, which gives no continuous model; "
               "build a ContactLoop from the law's equations)" if entry is not None and not entry.builtin
               else "")
        raise ParameterError(f"law = {type(law).__name__}: no continuous model{why}; contact_loop "
                             f"supports {supported}")
    A, B, C, Bl = _joint(model)
    xc = v.real("surface", surface)
    r = v.real("reference", reference)
    g = v.nonnegative("lever_arm", lever_arm)
    q0 = v.real("start_position", start_position)
    ctl, desc = builder(law, A=A, B=B, C=C, Bl=Bl, reference=r, start_position=q0)
    nc = ctl.nc
    sx, ss = ctl.S[:, nc:nc + 4], ctl.S[:, :nc]
    ux, us = ctl.U[nc:nc + 4], ctl.U[:nc]
    M = np.zeros((4 + nc, 4 + nc))
    M[:4, :4] = A + np.outer(B, ux)
    M[:4, 4:] = np.outer(B, us)
    M[4:, :4] = sx
    M[4:, 4:] = ss
    m = np.concatenate([B * ctl.U[nc + 5], ctl.S[:, nc + 5]])
    f = np.concatenate([B * ctl.U[nc + 4] + g * Bl, ctl.S[:, nc + 4]])
    names = ("x1", "x2", "x3", "x4") + ctl.names
    description = (f"{desc}; continuous loop, contact at xc = {xc:g} rad, lever arm {g:g} ({_NOT_LINEAR})")
    holds_force = (isinstance(law, (DirectForceController, ObserverDirectForceController))
                   and math.isfinite(law.force_integral_time))
    if holds_force:
        return _ForceHoldingLoop(M, m, f, position=2, velocity=3, surface=xc, state_names=names,
                                 description=description, force_reference=r)
    return ContactLoop(M, m, f, position=2, velocity=3, surface=xc, state_names=names, description=description)


def _integral_observer(law: Any, model: Any, *, surface: float, reference: float,
                       lever_arm: float) -> ContactLoop:
    """The loop of the integral-action law: plant, estimate and load estimate (9 states)."""
    xc = v.real("surface", surface)
    g = v.nonnegative("lever_arm", lever_arm)
    parts = integral_impedance_loop(model, law.feedback, law.observer, xr=v.real("reference", reference),
                                    force_scaling=law.force_scaling, lever_arm=g)
    fb = law.feedback
    desc = (f"ObserverIntegralImpedanceController (6.8) with a load state, K = {fb.K:g}, D = {fb.D:g}, "
            f"R = {fb.R:g}, c = {parts.force_scaling:g}, N = {parts.load_gain:g}; continuous loop, contact at "
            f"xc = {xc:g} rad, lever arm {g:g} ({_NOT_LINEAR})")
    names = ("x1", "x2", "x3", "x4", "xhat1", "xhat2", "xhat3", "xhat4", "dhat")
    return ContactLoop(parts.A_free, parts.reference_offset, parts.force_input, position=2, velocity=3,
                       surface=xc, state_names=names, description=desc)
