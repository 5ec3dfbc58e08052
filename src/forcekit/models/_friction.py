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
"""

from __future__ import annotations

from dataclasses import dataclass

from .._core import validate as v
from .._core.errors import ParameterError

__all__ = ["JointFriction"]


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
