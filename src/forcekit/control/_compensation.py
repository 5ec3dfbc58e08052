"""Chapter 7's compensations in the controller: resolver ripple and friction.

Both act in the controller, around a law (:class:`Compensated`):

* **Resolver ripple** (eq. (7.1)) is removed from the *measurement*, before the
  law sees it: the position the law differentiates (chapter 5) or feeds its
  observer (chapter 6) is already corrected, as on the robot, where the
  compensation sits in the controller ahead of the differentiation (sec. 7.1).
  The sensor model stays what the robot has; only the controller's reading of
  it changes.
* **Friction** (sec. 7.2) is added to the *command*, after the law: Coulomb
  feedforward ``Fc sign(v)`` outside a deadband ``|v| <= deadband`` and a
  viscous term ``Fv v``, with ``v`` the law's own velocity estimate (the
  observer's ``velocity_estimate`` for the laws of chapter 6) or, for a law
  without one, a filtered derivative of the corrected position.

A bare law is unchanged: compensation is only what a :class:`Compensated`
wrapper adds, so every existing run stays as it was.  The wrapper follows the
controller contract (``Ts``, ``initial_state``, ``step``), so it runs in the
Python simulator (``engine="python"``) and in the runtime loop; it has no
compiled kernel.

Inversion of (7.1): :func:`correct_position` solves
``qm = q + sum_k a_k sin(k q + b_k)`` for ``q`` by Newton's method, started at
the explicit correction ``q0 = qm - sum_k a_k sin(k qm + b_k)`` (which is
(7.2): the ripple evaluated at the measured angle).  With ``k a_k << 1`` the
map is monotone, the error of ``q0`` is ``O(k a^2)`` and each Newton step
squares it: three steps reach rounding for any realistic ripple
(``sum k |a_k| < 1`` is required, else the map is not invertible).

References
----------
Henriksson 2000, eqs. (7.1)-(7.2), sec. 7.1-7.2, Fig 7.1-7.3;
B. Armstrong-Helouvry, P. Dupont, C. Canudas de Wit, "A survey of models,
analysis tools and compensation methods for the control of machines with
friction", Automatica 30(7), 1994, sec. 5 (Coulomb feedforward with a deadband).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np

from .._core import validate as v
from .._core.errors import ParameterError
from ._measurement import M_Q, Measurement

__all__ = ["ResolverCompensation", "FrictionCompensation", "Compensated", "correct_position",
           "NEWTON_STEPS"]

#: Newton steps after the explicit (7.2) start; each squares the error.
NEWTON_STEPS = 3


def _harmonics(owner: str, harmonics) -> tuple[tuple[int, float, float], ...]:
    out = []
    for i, h in enumerate(harmonics):
        if len(h) != 3 or int(h[0]) != h[0] or h[0] < 1:
            raise ParameterError(f"{owner}[{i}] = {h!r}: expected (k, a_k, b_k) with whole k >= 1")
        out.append((int(h[0]), v.real(f"{owner}[{i}].a", h[1]), v.real(f"{owner}[{i}].b", h[2])))
    slope = sum(k * abs(a) for k, a, _ in out)
    if slope >= 1.0:
        raise ParameterError(f"{owner}: sum k |a_k| = {slope:.4g}: expected < 1 (else qm = q + "
                             "ripple(q) is not invertible)")
    return tuple(out)


def correct_position(qm, harmonics, method: Literal["newton", "explicit"] = "newton"):
    """The true angle ``q`` behind a measured ``qm = q + sum_k a_k sin(k q + b_k)`` (7.1).

    Parameters
    ----------
    qm : float or array
        Measured angle(s) (rad).
    harmonics : sequence of (k, a_k, b_k)
        The ripple of (7.1), as :class:`~forcekit.models.PositionSensor` takes it.
    method : {'newton', 'explicit'}
        'explicit': (7.2), ``qm - sum a_k sin(k qm + b_k)``, error ``O(k a^2)``;
        'newton': that, then :data:`NEWTON_STEPS` Newton steps on (7.1).

    Returns
    -------
    float or ndarray
        As ``qm``.
    """
    if method not in ("newton", "explicit"):
        raise ParameterError(f"correct_position: method = {method!r}: expected 'newton' or 'explicit'")
    scalar = np.ndim(qm) == 0
    qm_a = np.asarray(qm, dtype=float)
    q = qm_a.copy()
    for k, a, b in harmonics:
        q = q - a * np.sin(k * qm_a + b)
    if method == "newton":
        for _ in range(NEWTON_STEPS):
            r = q - qm_a
            dr = np.ones_like(q)
            for k, a, b in harmonics:
                r = r + a * np.sin(k * q + b)
                dr = dr + k * a * np.cos(k * q + b)
            q = q - r / dr
    return float(q) if scalar else q


@dataclass(frozen=True)
class ResolverCompensation:
    """Removes the resolver ripple (7.1) from the measured position.

    Parameters
    ----------
    harmonics : tuple of (k, a_k, b_k)
        The ripple to remove (rad), e.g. an identified one
        (:class:`~forcekit.identification.ResolverRippleEstimator`).
    method : {'newton', 'explicit'}
        See :func:`correct_position`.
    """

    harmonics: tuple[tuple[int, float, float], ...]
    method: Literal["newton", "explicit"] = "newton"

    def __post_init__(self) -> None:
        object.__setattr__(self, "harmonics", _harmonics("ResolverCompensation.harmonics", self.harmonics))
        if self.method not in ("newton", "explicit"):
            raise ParameterError(f"ResolverCompensation.method = {self.method!r}: expected 'newton' "
                                 "or 'explicit'")

    def correct(self, qm):
        """The corrected position(s) (rad); see :func:`correct_position`."""
        return correct_position(qm, self.harmonics, self.method)

    def correct_scalar(self, qm: float) -> float:
        """One sample, in plain floats (the controller's per-sample path)."""
        q = qm
        for k, a, b in self.harmonics:
            q -= a * math.sin(k * qm + b)
        if self.method == "newton":
            for _ in range(NEWTON_STEPS):
                r, dr = q - qm, 1.0
                for k, a, b in self.harmonics:
                    r += a * math.sin(k * q + b)
                    dr += k * a * math.cos(k * q + b)
                q -= r / dr
        return q


@dataclass(frozen=True)
class FrictionCompensation:
    """Friction feedforward: ``Fc sign(v)`` outside ``|v| <= deadband``, plus ``Fv v`` (Nm).

    Parameters
    ----------
    coulomb : float
        Coulomb level Fc to feed forward (Nm), >= 0 (e.g. an identified one).
    viscous : float
        Viscous coefficient Fv (Nm s/rad), >= 0; 0 for none.
    deadband : float
        Velocity (motor rad/s) below which no Coulomb torque is added, > 0:
        it keeps estimation noise at rest from chattering the command.
    derivative_time_constant : float
        Tf (s) of the filtered derivative ``s/(Tf s + 1)`` of the corrected
        position that estimates ``v`` for a law without an observer.
    """

    coulomb: float
    viscous: float = 0.0
    deadband: float = 0.5
    derivative_time_constant: float = 0.01

    def __post_init__(self) -> None:
        object.__setattr__(self, "coulomb", v.nonnegative("FrictionCompensation.coulomb", self.coulomb))
        object.__setattr__(self, "viscous", v.nonnegative("FrictionCompensation.viscous", self.viscous))
        object.__setattr__(self, "deadband", v.positive("FrictionCompensation.deadband", self.deadband))
        object.__setattr__(self, "derivative_time_constant",
                           v.positive("FrictionCompensation.derivative_time_constant",
                                      self.derivative_time_constant))

    def torque(self, velocity: float) -> float:
        """The feedforward torque (Nm) at the estimated motor velocity (rad/s)."""
        coulomb = 0.0 if abs(velocity) <= self.deadband else math.copysign(self.coulomb, velocity)
        return coulomb + self.viscous * velocity


@dataclass(frozen=True, eq=False)
class Compensated:
    """A one-joint law with chapter 7's compensations around it.

    ``step`` corrects the measured position (``resolver``), steps the law on
    the corrected measurement and adds the friction feedforward (``friction``)
    to its torque.  The state is the law's state followed by two slots of the
    wrapper (the derivative filter's state and the last corrected position).

    Parameters
    ----------
    law : Controller
        A one-joint law (``Ts``, ``initial_state``, ``step``).
    resolver : ResolverCompensation, optional
    friction : FrictionCompensation, optional
    """

    law: Any
    resolver: ResolverCompensation | None = None
    friction: FrictionCompensation | None = None
    _velocity_slot: int | None = field(default=None, init=False, repr=False)

    def __post_init__(self) -> None:
        if not all(hasattr(self.law, n) for n in ("Ts", "initial_state", "step")):
            raise ParameterError(f"Compensated.law = {self.law!r}: expected a law with Ts, "
                                 "initial_state and step")
        if getattr(self.law, "n_joints", 1) != 1:
            raise ParameterError(f"Compensated.law has n_joints = {self.law.n_joints}: expected a "
                                 "one-joint law")
        for name, kind in (("resolver", ResolverCompensation), ("friction", FrictionCompensation)):
            value = getattr(self, name)
            if value is not None and not isinstance(value, kind):
                raise ParameterError(f"Compensated.{name} = {value!r}: expected a {kind.__name__} or None")
        slot = None
        for f in getattr(self.law, "state_fields", ()):
            if f.name == "velocity_estimate" and isinstance(f.slot, int):
                slot = f.slot
        object.__setattr__(self, "_velocity_slot", slot)

    # --- the contract, forwarded --------------------------------------------------
    @property
    def Ts(self) -> float:
        return float(self.law.Ts)

    @property
    def reference_unit(self) -> str:
        return getattr(self.law, "reference_unit", "rad")

    @property
    def uses_true_state(self) -> bool:
        return bool(getattr(self.law, "uses_true_state", False))

    @property
    def has_observer(self) -> bool:
        return bool(getattr(self.law, "has_observer", False))

    @property
    def velocity_source(self) -> str:
        """Where the friction feedforward reads ``v``: the law's observer or a filtered derivative."""
        return "observer" if self._velocity_slot is not None else "derivative"

    @functools.cached_property
    def _law_size(self) -> int:
        return int(np.asarray(self.law.initial_state(0.0, 0.0)).size)

    def _correct(self, q: float) -> float:
        return q if self.resolver is None else self.resolver.correct_scalar(q)

    def initial_state(self, position0: float, reference0: float) -> np.ndarray:
        """The law's fresh state at the corrected ``position0``, then [filter, last position]."""
        q0 = self._correct(float(position0))
        inner = np.asarray(self.law.initial_state(q0, reference0), dtype=float)
        return np.concatenate([inner, [q0, q0]])

    def law_state(self, state: np.ndarray) -> np.ndarray:
        """The law's own part of the state (a view)."""
        return state[:self._law_size]

    def step(self, state: np.ndarray, measurement: Measurement | np.ndarray) -> float:
        """One sample: correct the position, step the law, add the friction feedforward (Nm)."""
        m = measurement.to_array() if isinstance(measurement, Measurement) else np.array(measurement, float)
        n = self._law_size
        q = self._correct(float(m[M_Q]))
        m[M_Q] = q
        inner = state[:n]
        u = float(self.law.step(inner, m))
        if self.friction is not None:
            if self._velocity_slot is not None:
                vel = float(inner[self._velocity_slot])
            else:
                # filtered derivative s/(Tf s + 1) of the corrected position, exact pole
                tf = self.friction.derivative_time_constant
                a = math.exp(-self.Ts / tf)
                state[n] = a * state[n] + (1.0 - a) * q
                vel = (q - state[n]) / tf
            u += self.friction.torque(vel)
        state[n + 1] = q
        return u
