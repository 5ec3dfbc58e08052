"""Nonlinear friction of the motor: Coulomb friction with stiction (stick-slip).

The joint of (4.7) has only linear friction (D1, D2).  Section 7.2 of the
thesis shows what it leaves out: "the robot does not start to move until the
input torque exceeds 0.3 Nm", and once moving it "gets stuck at a lower level
(0.1 Nm)" (Fig 7.3).  :class:`JointFriction` models that on the motor, in the
units of the input torque:

* **slip** (motor velocity w1 != 0): a torque ``-coulomb sign(w1)`` (and
  ``-viscous w1`` on top of D1);
* **stick** (w1 = 0): the motor stays put while the torque friction must supply
  to hold it is at most ``static`` in magnitude; beyond that it breaks away.

Between samples each mode is linear with held inputs, so the simulator still
propagates exactly; the switches (w1 reaching 0, the holding torque reaching
``static``) are located like contact switches (Karnopp's stick-slip model with
exact event location).

References
----------
Henriksson 2000, sec. 7.2 and Fig 7.3; D. Karnopp, "Computer simulation of
stick-slip friction in mechanical dynamic systems", ASME J. Dyn. Syst. Meas.
Control 107(1), 1985; B. Armstrong-Helouvry, P. Dupont, C. Canudas de Wit, "A
survey of models, analysis tools and compensation methods for the control of
machines with friction", Automatica 30(7), 1994.

The modes and their switches are written once, as plain numeric functions
(:func:`holding_torque`, :func:`motor_guard`, :func:`settle`,
:func:`switch_motor`) that both simulation engines use (the compiled one
through :mod:`forcekit.models.kernels`).  The motor mode is kept as two numbers,
``stuck`` (1.0 held, 0.0 slipping) and ``sign`` (+1.0/-1.0, the slipping
direction); its guard is a witness in Drake's sense, direction
:data:`MOTOR_GUARD_DIRECTION`.
"""

from __future__ import annotations

from dataclasses import dataclass

import math

from .._core import validate as v
from .._core.jit import inline
from .._core.errors import ParameterError
from ._contact import POSITIVE_THEN_NEGATIVE

__all__ = ["JointFriction", "holding_torque", "motor_guard", "settle", "switch_motor",
           "initial_motor_mode", "MOTOR_GUARD_DIRECTION"]

#: A motor mode holds while its guard is >= 0 and ends where it drops below zero.
MOTOR_GUARD_DIRECTION = POSITIVE_THEN_NEGATIVE


@inline
def holding_torque(hold_row, x, u):
    """The torque (Nm) friction must supply to keep the motor still at ``x`` under ``u``.

    ``-(r x) - u`` with ``r`` the motor's row of the flow at w1 = 0 over B[1]
    (:func:`forcekit.simulation` prepares it).
    """
    acc = 0.0
    for j in range(x.shape[0]):
        acc += hold_row[j] * x[j]
    return -acc - u


@inline
def motor_guard(stuck, sign, static, hold_row, x, u):
    """Witness of the motor mode: ``Fs - |hold|`` while stuck, ``sign * w1`` while slipping.

    The mode holds while it is >= 0 (direction :data:`MOTOR_GUARD_DIRECTION`).
    """
    if stuck != 0.0:
        return static - abs(holding_torque(hold_row, x, u))
    return sign * x[1]


@inline
def settle(static, hold_row, x, u):
    """The motor mode at w1 = 0: ``(stuck, sign)``, stuck if friction can hold it.

    Otherwise it slips the way the net torque pushes (against the holding torque).
    """
    req = holding_torque(hold_row, x, u)
    if abs(req) <= static:
        return 1.0, 1.0
    return 0.0, -1.0 if req > 0.0 else 1.0


@inline
def switch_motor(stuck, sign, static, hold_row, x, u):
    """The next motor mode ``(stuck, sign)`` where its guard reaches zero at ``x``.

    Stuck, it breaks away against the holding torque; slipping, it stops
    (``x[1]`` set to 0, in place) and settles (:func:`settle`).
    """
    if stuck != 0.0:
        return 0.0, -1.0 if holding_torque(hold_row, x, u) > 0.0 else 1.0
    x[1] = 0.0
    return settle(static, hold_row, x, u)


@inline
def initial_motor_mode(static, hold_row, x, u):
    """The motor mode at the first step: settled when ``w1 = 0``, else slipping its way."""
    if x[1] == 0.0:
        return settle(static, hold_row, x, u)
    return 0.0, math.copysign(1.0, x[1])


@dataclass(frozen=True)
class JointFriction:
    """Coulomb friction with stiction on the motor, in input-torque units (Nm).

    Parameters
    ----------
    coulomb : float
        Sliding friction torque Fc (Nm), >= 0.
    static : float
        Breakaway torque Fs (Nm), >= coulomb.  Defaults to ``coulomb``.
    viscous : float
        Extra viscous friction (Nm s/rad) on top of the model's D1, >= 0.

    Examples
    --------
    The values read off the thesis' Fig 7.3:

    >>> JointFriction(coulomb=0.1, static=0.3)
    JointFriction(coulomb=0.1, static=0.3, viscous=0.0)
    """

    coulomb: float
    static: float | None = None
    viscous: float = 0.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "coulomb", v.nonnegative("JointFriction.coulomb", self.coulomb))
        static = self.coulomb if self.static is None else self.static
        object.__setattr__(self, "static", v.nonnegative("JointFriction.static", static))
        if self.static < self.coulomb:
            raise ParameterError(f"JointFriction.static = {self.static!r}: expected >= coulomb "
                                 f"= {self.coulomb!r} (breakaway takes at least the sliding torque)")
        object.__setattr__(self, "viscous", v.nonnegative("JointFriction.viscous", self.viscous))

    @property
    def is_zero(self) -> bool:
        return self.coulomb == 0 and self.static == 0 and self.viscous == 0
