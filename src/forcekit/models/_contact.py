"""The one-sided contact spring of Henriksson 2000, eq. (5.1).

    F = 0                                   if x3 <= xc
    F = max(0, k (x3 - xc) + c (x4 - xc'))  if x3 >  xc

with x3 the arm position (motor rad), xc the surface position (a constant or a
:class:`~forcekit.signals.Signal`), k the stiffness (N/rad) and c an optional
contact damping (N s/rad); the ``max`` keeps a damped surface from pulling.

The force pushes the arm back: it reaches the plant as the load torque
``lever_arm * F`` on the arm, ``lever_arm`` being the lever arm from the joint
axis to the contact point reflected to the motor side (m, i.e. Nm of motor-side
torque per newton).  A spring that only *measures* (the controller sees the
force, the plant does not feel it) is the thesis' analysis simplification of
eqs. (5.8)-(5.9); it is an explicit choice, :meth:`ContactSpring.measuring_only`.

The hybrid semantics of the contact are written once, as plain numeric
functions (:func:`contact_guard`, :func:`contact_force`): the Python engine
calls them, the compiled engine calls their twins compiled from this source
(:mod:`forcekit.models.kernels`).  The guard is a witness function in Drake's
sense, declared with its direction (:data:`CONTACT_GUARD_DIRECTION`).

References
----------
Drake, ``systems::WitnessFunction`` and ``WitnessFunctionDirection`` (a guard
declared once with the sign changes that trigger it).
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np

from .._core import validate as v
from .._core.jit import inline
from .._core.deprecation import renamed_keyword

__all__ = ["ContactSpring", "IRB2000_LEVER_ARM", "contact_guard", "contact_force",
           "CROSSES_ZERO", "POSITIVE_THEN_NEGATIVE", "CONTACT_GUARD_DIRECTION"]

#: Witness directions: which sign changes of a guard are events.  CROSSES_ZERO: the
#: mode is ``guard > 0`` and every change of that is one; POSITIVE_THEN_NEGATIVE:
#: the mode holds while ``guard >= 0`` and ends where the guard drops below zero.
CROSSES_ZERO, POSITIVE_THEN_NEGATIVE = 0, 1

#: The contact guard enters contact upwards and leaves it downwards.
CONTACT_GUARD_DIRECTION = CROSSES_ZERO


@inline
def contact_guard(x3, x4, xc, xcd, c_over_k):
    """Witness of the contact: positive exactly when the spring-damper of (5.1) pushes.

    ``min(x3 - xc, x3 - xc + (c/k)(x4 - xc'))``: the penetration, and the force
    over k (the damped spring lets go when the force, not the penetration,
    reaches zero).  Direction :data:`CONTACT_GUARD_DIRECTION`.
    """
    pen = x3 - xc
    return min(pen, pen + c_over_k * (x4 - xcd))


@inline
def contact_force(x3, x4, xc, xcd, k, damping):
    """Contact force (N) of (5.1) at one instant (scalars)."""
    pen = x3 - xc
    if pen > 0.0:
        return max(k * pen + damping * (x4 - xcd), 0.0)
    return 0.0

#: Lever arm (m, motor side) of the thesis' pen on IRB2000 joint 1: an estimate, not a
#: measurement.  The thesis does not state it; in Figs 6.7/6.8 compliance control holds
#: a push of about 50 N with about 0.3 Nm of motor torque, and 0.3 / 50 = 0.006.
IRB2000_LEVER_ARM = 0.006

_DEFAULT = object()  # tells an omitted lever_arm from one given explicitly


@dataclass(frozen=True, init=False)
class ContactSpring:
    """A one-sided spring-damper surface, eq. (5.1), that pushes back on the arm.

    Parameters
    ----------
    k : float
        Contact stiffness (N/rad, per motor radian of arm position). The thesis'
        screen and pen measured 5 N/rad.
    damping : float
        Contact damping c (N s/rad); 0 for the thesis' pure spring.
    lever_arm : float
        Lever arm r from the joint axis to the contact point, reflected to the
        motor side (m): the contact force F puts the load torque ``r F`` (Nm) on
        the arm, decelerating it.  Default :data:`IRB2000_LEVER_ARM` = 0.006 m,
        the estimate for the thesis' pen on IRB2000 joint 1 (like ``k = 5``, the
        default describes the thesis' set-up); measure it for your robot.
        ``0`` makes a measuring-only spring; say so with :meth:`measuring_only`.
    load_gain : float, optional
        Deprecated alias of ``lever_arm`` (keyword only); warns.

    Notes
    -----
    How to measure the lever arm: with the arm at rest, apply a known force F
    at the contact point (a spring balance, or the force sensor against a
    stiff surface) and read the motor torque u that holds the arm still
    (the controller's command, averaged); then ``r = u / F``.  Any stationary
    contact gives the same ratio, since at rest the motor torque balances the
    load torque through the joint spring (friction aside).  The thesis gives no value; 0.006 m
    is this ratio read from Figs 6.7/6.8 (0.3 Nm for 50 N), an estimate.

    References
    ----------
    Henriksson 2000, eq. (5.1) and Fig 5.3; Figs 6.7/6.8 (the lever arm
    estimate); eqs. (5.8)-(5.9) (the measuring-only analysis model).

    Examples
    --------
    >>> wall = ContactSpring(k=500.0)                 # pushes through 0.006 m
    >>> probe = ContactSpring.measuring_only(k=5.0)   # the analysis model of (5.8)-(5.9)
    >>> probe.acts_on_arm
    False
    """

    k: float = 5.0
    damping: float = 0.0
    lever_arm: float = IRB2000_LEVER_ARM

    def __init__(self, k: float = 5.0, damping: float = 0.0, lever_arm: float = _DEFAULT,  # type: ignore[assignment]
                 *, load_gain: float | None = None) -> None:
        lever_arm = renamed_keyword("ContactSpring", "lever_arm", lever_arm, "load_gain", load_gain,
                                    new_default=_DEFAULT)
        if lever_arm is _DEFAULT:
            lever_arm = IRB2000_LEVER_ARM
        object.__setattr__(self, "k", v.positive("ContactSpring.k", k))
        object.__setattr__(self, "damping", v.nonnegative("ContactSpring.damping", damping))
        name = "ContactSpring.load_gain" if load_gain is not None else "ContactSpring.lever_arm"
        object.__setattr__(self, "lever_arm", v.nonnegative(name, lever_arm))

    @classmethod
    def measuring_only(cls, k: float = 5.0, damping: float = 0.0) -> ContactSpring:
        """A spring whose force is measured but does not act on the arm (``lever_arm = 0``).

        The controller sees the force; the plant does not feel it.  This is the
        analysis model of the thesis' eqs. (5.8)-(5.9) (the contact enters the
        loop through the controller only), not a physical wall.
        """
        return cls(k=k, damping=damping, lever_arm=0.0)

    @property
    def acts_on_arm(self) -> bool:
        """True if the contact force loads the arm (``lever_arm > 0``)."""
        return self.lever_arm > 0.0

    @property
    def load_gain(self) -> float:
        """Deprecated name of :attr:`lever_arm`."""
        warnings.warn("ContactSpring.load_gain is deprecated: use lever_arm", DeprecationWarning,
                      stacklevel=2)
        return self.lever_arm

    def force(self, x3, x4, xc, xc_dot=0.0):
        """Contact force (N) for arm position/velocity and surface position/velocity (vectorised)."""
        x3, x4 = np.asarray(x3, float), np.asarray(x4, float)
        pen = x3 - xc
        f = self.k * pen + self.damping * (x4 - xc_dot)
        return np.where(pen > 0.0, np.maximum(f, 0.0), 0.0)
