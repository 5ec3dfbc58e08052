"""Observer-based force control, chapter 6: the laws as discrete controllers.

All three share one compiled kernel: an exact discrete observer (6.3) feeding
an LQR state feedback (6.1)-(6.2),

* impedance control (6.8):   u = -L (xhat - x_ref) - c F,
* compliance control (6.9):  u = -L (xhat - x_ref),
* direct force control (6.10): u = -L xhat + lr r, with r from an outer PI force
  loop with anti-windup (Fig C.4),

and, with a kernel of its own, impedance control with integral action,
``u = -L (xhat - x_ref) - c F + N dhat``, its observer augmented with a constant
load torque on the arm (:class:`ObserverIntegralImpedanceController`),

with ``x_ref = [xr, 0, xr, 0]``.  The impedance law can start as compliance
control and switch the force term on at ``switch_time`` (the manual switch of
Figs C.3/C.7); the switch is bumpless: the jump c F is taken up by an offset
that decays with ``bumpless_time_constant``.

References
----------
Henriksson 2000, eqs. (6.3), (6.8)-(6.10); Appendix C, Figs C.3, C.4, C.7, C.8.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from .._core import validate as v
from .._core.errors import ParameterError
from . import _layout as k
from ._controller import Controller, check_limits
from ._load_observer import LoadObserverDesign
from ._lqr import StateFeedbackDesign
from ._observer import ObserverDesign
from ._registry import register_kernel
from ._state_view import StateField
from ._tunable import (Tunable, damping_tunable, gain_tunable, integral_time_tunable,
                       redesign_feedback, stiffness_tunable)

__all__ = ["ObserverImpedanceController", "ObserverComplianceController",
           "ObserverDirectForceController", "ObserverIntegralImpedanceController", "StationaryForm",
           "load_compensation"]

_INF = math.inf


@dataclass(frozen=True)
class StationaryForm:
    """An observer law at rest, as the linear equations a loop equilibrium solves.

    ``u = -L xhat + reference_gain r - force_scaling F``, with the observer (6.3)
    at rest; ``r`` is the reference itself (position laws) or, when
    ``holds_force``, whatever position reference the force integrator settles
    at so that ``F`` equals the reference (direct force control (6.10)).

    Attributes
    ----------
    L : ndarray (4,)
        State feedback gain (Nm per state unit).
    observer : ObserverDesign
        The observer (``Phi``, ``Gu``, ``Gf``, ``Kc``).
    reference_gain : float
        Gain on r (Nm/rad): ``l1 + l3`` for the position laws, ``lr`` for direct force control.
    force_scaling : float
        c (Nm/N): the force term of impedance control (6.8); 0 otherwise.
    holds_force : bool
        True if an integrator drives the force to the reference (direct force control).
    """

    L: np.ndarray
    observer: ObserverDesign
    reference_gain: float
    force_scaling: float
    holds_force: bool


def _conformance_designs():
    # the thesis' joint, a stiff impedance design and the Butterworth observer (sec. 6.4)
    from ..models import irb2000_joint1
    from ._lqr import lqr_design
    from ._observer import butterworth_observer

    joint = irb2000_joint1()
    return lqr_design(joint, K=40, D=1), lqr_design(joint, K=5, D=1), butterworth_observer(joint, 110)


_COMMON_FIELDS = (
    StateField("observer_state", "rad, rad/s, rad, rad/s", "The observer's estimate xhat = [phi1, w1, phi2, w2] "
               "of the plant state (6.3), corrected with the last sample.", slot=slice(k.OB_S_XH, k.OB_S_XH + 4)),
    StateField("velocity_estimate", "rad/s", "The observer's estimate of the motor velocity w1.",
               slot=k.OB_S_XH + 1),
    StateField("previous_torque", "Nm", "The torque command of the last sample (the observer's next "
               "prediction input).", slot=k.OB_S_UP),
    StateField("previous_force", "N", "The force measured at the last sample.", slot=k.OB_S_FP),
    StateField("started", "1", "1 once the first sample was taken (the observer predicts from then on).",
               slot=k.OB_S_STARTED),
)


_REDESIGN = ("a new LQR design (6.1)-(6.2): lqr_design on the design's model with its R, q3 and "
             "q4 (one Riccati solve, milliseconds); c = (l1 + l3)/K, lr and N follow the new L "
             "unless given explicitly; the observer is kept")


class _RedesignedWeights:
    """K and D of an observer law: the LQR weights its feedback L was designed with."""

    def _weight_tunables(self) -> tuple[Tunable, ...]:
        fb = self.feedback
        return (stiffness_tunable(fb.K, "N/rad", "the LQR weight on the motor position, the desired "
                                  "stiffness with c = (l1 + l3)/K (5.6); positive, so that c is "
                                  "defined", _REDESIGN),
                damping_tunable(fb.D, "N s/rad", "the LQR weight on the motor velocity, the desired "
                                "damping; a weight is not negative", _REDESIGN))

    def tunable(self) -> dict[str, Tunable]:
        """K and D, the LQR weights of (6.1)-(6.2): a change redesigns L (see :attr:`Tunable.redesign`)."""
        return {t.name: t for t in self._weight_tunables()}

    def _with_checked(self, values: dict[str, float]) -> Controller:
        weights = {name: values.pop(name) for name in ("K", "D") if name in values}
        if weights:
            values["feedback"] = redesign_feedback(self.feedback, **weights)
        return dataclasses.replace(self, **values)


class _ObserverLaw(_RedesignedWeights, Controller):
    state_size = k.OB_NS
    has_observer = True
    state_fields = _COMMON_FIELDS
    # the linear part: observer started, the impedance force term switched on
    _logic_states = {k.OB_S_STARTED: 1.0, k.OB_S_ON: 1.0}
    _state_names = ("phi1_hat", "w1_hat", "phi2_hat", "w2_hat", "force_integral",
                    "bumpless_offset", "position_offset", "position_reference", "switched_on",
                    "previous_torque", "previous_force", "started")

    def linear_state(self, state: np.ndarray) -> np.ndarray:
        """As :meth:`Controller.linear_state`; before the first step (no prediction
        yet) the estimate is taken back one period, so that the exported system's
        prediction lands on it."""
        state = np.array(state, dtype=float)
        if state[k.OB_S_STARTED] == 0.0:
            xh = state[k.OB_S_XH:k.OB_S_XH + 4]
            rhs = (xh - self.observer.Gu * state[k.OB_S_UP] - self.observer.Gf * state[k.OB_S_FP])
            state[k.OB_S_XH:k.OB_S_XH + 4] = np.linalg.solve(self.observer.Phi, rhs)
        return super().linear_state(state)

    def _check_designs(self) -> None:
        name = type(self).__name__
        if not isinstance(self.feedback, StateFeedbackDesign):
            raise ParameterError(f"{name}.feedback = {self.feedback!r}: expected a StateFeedbackDesign")
        if not isinstance(self.observer, ObserverDesign):
            raise ParameterError(f"{name}.observer = {self.observer!r}: expected an ObserverDesign")
        if self.feedback.L.shape != self.observer.Ko.shape:
            raise ParameterError(f"{name}: feedback and observer are for models of different order")
        object.__setattr__(self, "torque_limit",
                           v.positive(f"{name}.torque_limit", self.torque_limit, allow_inf=True))

    @property
    def Ts(self) -> float:
        """Sample period (s): the observer's."""
        return self.observer.Ts

    def _base(self, law: float) -> np.ndarray:
        p = np.zeros(k.OB_NP)
        p[k.OB_LAW], p[k.OB_UMAX], p[k.OB_TS] = law, self.torque_limit, self.Ts
        p[k.OB_TSW], p[k.OB_ABUMP] = -_INF, 0.0
        p[k.OB_RMIN], p[k.OB_RMAX] = -_INF, _INF
        p[k.OB_L:k.OB_L + 4] = self.feedback.L
        p[k.OB_PHI:k.OB_PHI + 16] = self.observer.Phi.reshape(-1)
        p[k.OB_GU:k.OB_GU + 4] = self.observer.Gu
        p[k.OB_GF:k.OB_GF + 4] = self.observer.Gf
        p[k.OB_KC:k.OB_KC + 4] = self.observer.Kc
        return p

    def initial_state(self, position0: float, reference0: float) -> np.ndarray:
        """Observer at rest on the first measured position (the robot starts at rest)."""
        s = np.zeros(k.OB_NS)
        s[k.OB_S_XH + 0] = s[k.OB_S_XH + 2] = position0
        s[k.OB_S_R0] = s[k.OB_S_RPOS] = position0
        return s

    @staticmethod
    def estimate(state: np.ndarray) -> np.ndarray:
        """The observer's state estimate [phi1, w1, phi2, w2] held in a controller state."""
        return state[k.OB_S_XH:k.OB_S_XH + 4]

    def stationary_form(self) -> StationaryForm:
        """The law at rest as linear equations (for :func:`forcekit.analysis.observer_loop_equilibrium`)."""
        L = self.feedback.L
        return StationaryForm(L=L, observer=self.observer, reference_gain=L[0] + L[2],
                              force_scaling=0.0, holds_force=False)


@register_kernel("observer_step")
@dataclass(frozen=True)
class ObserverImpedanceController(_ObserverLaw):
    """Observer-based impedance control, eq. (6.8): u = -L (xhat - x_ref) - c F.

    Parameters
    ----------
    feedback : StateFeedbackDesign
        L, and the default force scaling c = (l1 + l3)/K.
    observer : ObserverDesign
        The observer and the sample period.
    force_scaling : float, optional
        c (Nm/N); default ``feedback.c`` so K keeps the meaning of (5.6).
    torque_limit : float
        Saturation (Nm).
    switch_time : float
        Before this time (s) the law is compliance control (6.9); from it on the
        force term is on. Default -inf: impedance control throughout.
    bumpless_time_constant : float
        Decay (s) of the offset that makes the switch bumpless.
    """

    feedback: StateFeedbackDesign
    observer: ObserverDesign
    force_scaling: float | None = None
    torque_limit: float = _INF
    switch_time: float = -_INF
    bumpless_time_constant: float = 0.5

    def __post_init__(self) -> None:
        self._check_designs()
        n = type(self).__name__
        if self.force_scaling is not None:
            object.__setattr__(self, "force_scaling", v.nonnegative(f"{n}.force_scaling", self.force_scaling))
        elif not math.isfinite(self.feedback.c):
            raise ParameterError(f"{n}: feedback.c is undefined (K = 0): expected force_scaling")
        object.__setattr__(self, "switch_time", v.real(f"{n}.switch_time", self.switch_time, allow_inf=True))
        object.__setattr__(self, "bumpless_time_constant",
                           v.positive(f"{n}.bumpless_time_constant", self.bumpless_time_constant))

    _reads = ("time", "position[0]", "force[0]", "reference[0]")
    state_fields = _COMMON_FIELDS + (
        StateField("bumpless_offset", "Nm", "The decaying offset that takes up the jump c F when the force "
                   "term switches on.", slot=k.OB_S_BUMP),
        StateField("switched_on", "1", "1 once the force term of (6.8) is on (from switch_time).",
                   slot=k.OB_S_ON),
    )

    @property
    def c(self) -> float:
        return self.feedback.c if self.force_scaling is None else self.force_scaling

    def law_at(self, t: float) -> Controller:
        """Compliance control (6.9) before ``switch_time``, itself from then on."""
        if self.switch_time > t:
            return ObserverComplianceController(self.feedback, self.observer, torque_limit=self.torque_limit)
        return self

    def designed_gains(self) -> dict[str, float]:
        """``{"c": c}``, the force scaling in use (Nm/N)."""
        return {"c": float(self.c)}

    def stationary_form(self) -> StationaryForm:
        """As :meth:`ObserverComplianceController.stationary_form`, with the force term c F (6.8)."""
        L = self.feedback.L
        return StationaryForm(L=L, observer=self.observer, reference_gain=L[0] + L[2],
                              force_scaling=self.c, holds_force=False)

    @classmethod
    def conformance_examples(cls) -> tuple[ObserverImpedanceController, ...]:
        """Representative values for the conformance suite: throughout, and switched on at 0.5 s."""
        fb, _, ob = _conformance_designs()
        return (cls(fb, ob, torque_limit=0.6), cls(fb, ob, torque_limit=0.6, switch_time=0.5))

    def parameters(self) -> np.ndarray:
        p = self._base(k.OB_LAW_IMPEDANCE)
        p[k.OB_C] = self.c
        p[k.OB_TSW] = self.switch_time
        p[k.OB_ABUMP] = math.exp(-self.Ts / self.bumpless_time_constant)
        return p

    def initial_state(self, position0: float, reference0: float) -> np.ndarray:
        s = super().initial_state(position0, reference0)
        s[k.OB_S_ON] = 1.0 if math.isinf(self.switch_time) and self.switch_time < 0 else 0.0
        return s


@register_kernel("observer_step")
@dataclass(frozen=True)
class ObserverComplianceController(_ObserverLaw):
    """Observer-based compliance control, eq. (6.9): u = -L (xhat - x_ref)."""

    feedback: StateFeedbackDesign
    observer: ObserverDesign
    torque_limit: float = _INF

    def __post_init__(self) -> None:
        self._check_designs()

    def parameters(self) -> np.ndarray:
        return self._base(k.OB_LAW_COMPLIANCE)

    @classmethod
    def conformance_examples(cls) -> tuple[ObserverComplianceController, ...]:
        """A representative value for the conformance suite."""
        _, soft, ob = _conformance_designs()
        return (cls(soft, ob, torque_limit=0.6),)


@register_kernel("observer_step")
@dataclass(frozen=True)
class ObserverDirectForceController(_ObserverLaw):
    """Observer-based direct force control, eq. (6.10) and Fig C.4.

    Inner loop ``u = -L xhat + lr r``; outer PI
    ``r = r0 + Kf (e + (1/Tif) int e)``, ``e = F_ref - F``, limited to
    ``position_limits`` with back-calculation, its integrator frozen while the
    torque saturates. The reference is the force (N).

    Parameters
    ----------
    feedback, observer
        As for :class:`ObserverImpedanceController`.
    force_gain : float
        Kf (rad/N).
    force_integral_time : float
        Tif (s).
    reference_gain : float, optional
        lr; default ``feedback.lr`` (unit stationary gain).
    position_limits : (float, float)
        Range of r (rad).
    tracking_time : float, optional
        Anti-windup tracking time (s); default Tif.
    torque_limit : float
        Saturation (Nm).
    """

    feedback: StateFeedbackDesign
    observer: ObserverDesign
    force_gain: float = 0.1
    force_integral_time: float = 0.5
    reference_gain: float | None = None
    position_limits: tuple[float, float] = (-_INF, _INF)
    tracking_time: float | None = None
    torque_limit: float = _INF

    reference_unit = "N"
    state_fields = _COMMON_FIELDS + (
        StateField("integrator", "rad", "Integral term of the outer PI force loop (a position), with "
                   "back-calculation and conditional integration.", slot=k.OB_S_INT),
        StateField("position_offset", "rad", "r0: the start position the outer loop adds to.", slot=k.OB_S_R0),
        StateField("position_reference", "rad", "The limited position reference r the inner loop tracked "
                   "at the last sample (6.10).", slot=k.OB_S_RPOS),
    )

    def __post_init__(self) -> None:
        self._check_designs()
        n = type(self).__name__
        object.__setattr__(self, "force_gain", v.positive(f"{n}.force_gain", self.force_gain))
        object.__setattr__(self, "force_integral_time",
                           v.positive(f"{n}.force_integral_time", self.force_integral_time, allow_inf=True))
        if self.reference_gain is not None:
            object.__setattr__(self, "reference_gain", v.real(f"{n}.reference_gain", self.reference_gain))
        object.__setattr__(self, "position_limits", check_limits(f"{n}.position_limits", self.position_limits))
        if self.tracking_time is not None:
            object.__setattr__(self, "tracking_time", v.positive(f"{n}.tracking_time", self.tracking_time))

    def tunable(self) -> dict[str, Tunable]:
        """K and D (the LQR weights: a change redesigns L and, unless given, lr), and the outer
        PI force loop's Kf and Tif (a change re-computes nothing)."""
        return {t.name: t for t in (
            *self._weight_tunables(),
            gain_tunable("force_gain", self.force_gain, "rad/N", "Kf of the outer PI force loop "
                         "(6.10); a gain of the sign that closes the loop is positive"),
            integral_time_tunable("force_integral_time", self.force_integral_time, self.Ts,
                                  "Tif of the outer PI force loop (6.10)"))}

    @property
    def reference_gain_value(self) -> float:
        """lr in use: ``reference_gain`` or the design's unit-gain value."""
        return self.feedback.lr if self.reference_gain is None else self.reference_gain

    def designed_gains(self) -> dict[str, float]:
        """``{"lr": lr}``, the reference gain in use (Nm/rad)."""
        return {"lr": float(self.reference_gain_value)}

    def stationary_form(self) -> StationaryForm:
        """u = -L xhat + lr r, the force integrator holding F at the reference."""
        return StationaryForm(L=self.feedback.L, observer=self.observer,
                              reference_gain=self.reference_gain_value, force_scaling=0.0, holds_force=True)

    @classmethod
    def conformance_examples(cls) -> tuple[ObserverDirectForceController, ...]:
        """A representative value for the conformance suite."""
        fb, _, ob = _conformance_designs()
        return (cls(fb, ob, force_gain=0.1, force_integral_time=0.5, torque_limit=0.6,
                    position_limits=(-50, 50)),)

    def parameters(self) -> np.ndarray:
        p = self._base(k.OB_LAW_FORCE)
        tif = self.force_integral_time
        tt = self.tracking_time if self.tracking_time is not None else tif
        p[k.OB_LR] = self.reference_gain_value
        p[k.OB_KF] = self.force_gain
        p[k.OB_INV_TI] = 0.0 if math.isinf(tif) else 1.0 / tif
        p[k.OB_AW] = 0.0 if math.isinf(tt) else self.Ts / tt
        p[k.OB_RMIN], p[k.OB_RMAX] = self.position_limits
        return p


def load_compensation(feedback: StateFeedbackDesign, load_column) -> float:
    """The gain N (Nm/Nm) of ``u = ... + N dhat`` that holds a constant arm load at the designed rest.

    A constant load torque ``d`` on the arm deflects the gearbox at rest:
    ``A x + B u + B_load d = 0`` with the arm at ``x3`` gives the static
    deflection ``x_d d`` (the state at rest with ``x3 = 0``) and the torque
    ``u_d d`` that holds it.  The law ``u = -L (xhat - x_ref) - c F + N dhat``
    with the exact estimate ``xhat = x3 [1, 0, 1, 0] + x_d d``, ``dhat = d`` at
    rest then reads ``(l1 + l3)(xr - x3) - c F = (u_d + L x_d - N) d``, so
    ``N = u_d + L x_d`` leaves the designed impedance relation
    ``F = ((l1 + l3)/c)(xr - x3)`` (5.6) exact under any constant load.
    """
    A, B = np.asarray(feedback.A, float), np.asarray(feedback.B, float).reshape(-1)
    Bl = np.asarray(load_column, float).reshape(-1)
    # unknowns [x1, x2, x4, u] with x3 = 0:  A x + B u = -B_load
    M = np.column_stack([A[:, 0], A[:, 1], A[:, 3], B])
    try:
        x1, x2, x4, u = np.linalg.solve(M, -Bl)
    except np.linalg.LinAlgError:
        raise ParameterError("the joint has no unique rest deflection under a load torque on the arm "
                             "(singular static equations): expected a joint with a gearbox stiffness") from None
    return float(u + feedback.L @ np.array([x1, x2, 0.0, x4]))


_LOAD_FIELDS = (
    StateField("observer_state", "rad, rad/s, rad, rad/s", "The observer's estimate xhat = [phi1, w1, phi2, w2] "
               "of the plant state, corrected with the last sample.", slot=slice(k.OL_S_XH, k.OL_S_XH + 4)),
    StateField("velocity_estimate", "rad/s", "The observer's estimate of the motor velocity w1.",
               slot=k.OL_S_XH + 1),
    StateField("load_estimate", "Nm", "The observer's estimate of the constant load torque on the arm "
               "(positive decelerating it): the integral action.", slot=k.OL_S_LOAD),
    StateField("previous_torque", "Nm", "The torque command of the last sample (the observer's next "
               "prediction input).", slot=k.OL_S_UP),
    StateField("previous_force", "N", "The force measured at the last sample.", slot=k.OL_S_FP),
    StateField("started", "1", "1 once the first sample was taken (the observer predicts from then on).",
               slot=k.OL_S_STARTED),
)


@register_kernel("observer_load_step")
@dataclass(frozen=True)
class ObserverIntegralImpedanceController(_RedesignedWeights, Controller):
    """Observer-based impedance control (6.8) with integral action through a load-torque state.

    ``u = -L (xhat - x_ref) - c F + N dhat``, with ``[xhat, dhat]`` from the
    observer of the joint augmented with a constant load torque ``d`` on the
    arm (:func:`~forcekit.control.load_observer`) and ``N``
    (:func:`load_compensation`) the torque that holds a unit load without
    moving the arm off the impedance relation.

    Why this form of integral action: the offset of sec. 6.3 comes from a
    constant torque on the arm that the observer's model lacks (the contact
    force through the lever arm, or any load).  Modelling that torque as a
    constant state (Johnson 1971; Franklin, Powell & Workman 1998, sec. 8.5)
    puts the integrator where the error enters: at rest the innovation is zero,
    so the estimate is exact and the law ends at its designed equilibrium
    (5.5)-(5.6), ``F = ((l1 + l3)/c)(xr - x3)``, for the arm, whatever the lever
    arm.  An integrator on the impedance error of the *measured* (motor)
    position would instead hold the relation for the motor angle, off by the
    gearbox deflection under the load, and a new LQR would change the designed
    L.  Here L, c and K keep their meaning (the feedback is the same
    :func:`~forcekit.control.lqr_design`), the integral dynamics are the
    observer's (its fifth pole), and the observer runs on the applied, limited
    torque, so the load estimate does not wind up while the torque saturates
    (Astrom & Wittenmark 1997, ch. 9, actuator saturation and windup).

    Parameters
    ----------
    feedback : StateFeedbackDesign
        L, and the default force scaling c = (l1 + l3)/K.
    observer : LoadObserverDesign
        The augmented observer and the sample period.
    force_scaling : float, optional
        c (Nm/N); default ``feedback.c``.
    torque_limit : float
        Saturation (Nm).

    References
    ----------
    Henriksson 2000, eqs. (6.1)-(6.3), (6.8), (5.5)-(5.6), sec. 6.3.  C. D. Johnson,
    IEEE TAC 16(6), 1971.  G. F. Franklin, J. D. Powell and M. L. Workman,
    *Digital Control of Dynamic Systems*, 3rd ed., 1998, sec. 8.5.  K. J. Astrom and
    B. Wittenmark, *Computer-Controlled Systems*, 3rd ed., 1997, chs. 4 and 9.
    """

    feedback: StateFeedbackDesign
    observer: LoadObserverDesign
    force_scaling: float | None = None
    torque_limit: float = _INF

    state_size = k.OL_NS
    has_observer = True
    state_fields = _LOAD_FIELDS
    _reads = ("position[0]", "force[0]", "reference[0]")
    _logic_states = {k.OL_S_STARTED: 1.0}
    _state_names = ("phi1_hat", "w1_hat", "phi2_hat", "w2_hat", "load_hat", "previous_torque",
                    "previous_force", "started")

    def __post_init__(self) -> None:
        n = type(self).__name__
        if not isinstance(self.feedback, StateFeedbackDesign):
            raise ParameterError(f"{n}.feedback = {self.feedback!r}: expected a StateFeedbackDesign")
        if not isinstance(self.observer, LoadObserverDesign):
            raise ParameterError(f"{n}.observer = {self.observer!r}: expected a LoadObserverDesign "
                                 "(forcekit.control.load_observer)")
        if self.feedback.L.shape != (4,) or self.observer.Ko.shape != (5,):
            raise ParameterError(f"{n}: feedback and observer are not for the two-mass joint "
                                 "(L of 4 and an augmented observer of 5 states expected)")
        if self.force_scaling is not None:
            object.__setattr__(self, "force_scaling", v.nonnegative(f"{n}.force_scaling", self.force_scaling))
        elif not math.isfinite(self.feedback.c):
            raise ParameterError(f"{n}: feedback.c is undefined (K = 0): expected force_scaling")
        object.__setattr__(self, "torque_limit", v.positive(f"{n}.torque_limit", self.torque_limit,
                                                            allow_inf=True))

    @property
    def Ts(self) -> float:
        """Sample period (s): the observer's."""
        return self.observer.Ts

    @property
    def c(self) -> float:
        return self.feedback.c if self.force_scaling is None else self.force_scaling

    @property
    def load_gain(self) -> float:
        """N (Nm/Nm), the gain on the load estimate (:func:`load_compensation`)."""
        return load_compensation(self.feedback, self.observer.load_column)

    @property
    def stiffness(self) -> float:
        """The designed impedance stiffness (l1 + l3)/c (N/rad) of (5.6); K for the default c."""
        return self.feedback.servo_stiffness / self.c if self.c > 0 else _INF

    def designed_gains(self) -> dict[str, float]:
        """``{"c": c, "N": N}``: the force scaling (Nm/N) and the gain on the load estimate."""
        return {"c": float(self.c), "N": self.load_gain}

    def equilibrium(self, *, contact, reference: float, surface: float):
        """``(x_inf, F_inf)`` of (5.5)-(5.6) with K = (l1 + l3)/c: with the integral action exact.

        Holds for any lever arm of the contact, since the load state takes up
        the torque the force puts on the arm.  The arm position (rad) and the
        contact force (N).
        """
        from ._equilibrium import impedance_equilibrium

        return impedance_equilibrium(self.stiffness, contact.k, reference, surface)

    @classmethod
    def conformance_examples(cls) -> tuple[ObserverIntegralImpedanceController, ...]:
        """Representative values for the conformance suite: limited, and the observer told the lever arm."""
        from ..models import irb2000_joint1
        from ._load_observer import load_observer

        fb, _, _ = _conformance_designs()
        joint = irb2000_joint1()
        return (cls(fb, load_observer(joint, 110), torque_limit=0.6),
                cls(fb, load_observer(joint, 110, lever_arm=0.006), torque_limit=0.6))

    def parameters(self) -> np.ndarray:
        ob = self.observer.augmented
        p = np.zeros(k.OL_NP)
        p[k.OL_C], p[k.OL_UMAX], p[k.OL_NLOAD] = self.c, self.torque_limit, self.load_gain
        p[k.OL_L:k.OL_L + 4] = self.feedback.L
        p[k.OL_PHI:k.OL_PHI + 25] = ob.Phi.reshape(-1)
        p[k.OL_GU:k.OL_GU + 5] = ob.Gu
        p[k.OL_GF:k.OL_GF + 5] = ob.Gf
        p[k.OL_KC:k.OL_KC + 5] = ob.Kc
        return p

    def initial_state(self, position0: float, reference0: float) -> np.ndarray:
        """Observer at rest on the first measured position, no load (the robot starts at rest)."""
        s = np.zeros(k.OL_NS)
        s[k.OL_S_XH + 0] = s[k.OL_S_XH + 2] = position0
        return s

    @staticmethod
    def estimate(state: np.ndarray) -> np.ndarray:
        """The observer's estimate [phi1, w1, phi2, w2, d] held in a controller state."""
        return state[k.OL_S_XH:k.OL_S_XH + 5]

    def linear_state(self, state: np.ndarray) -> np.ndarray:
        """As :meth:`Controller.linear_state`; before the first step the estimate is taken back
        one period, so that the exported system's prediction lands on it."""
        state = np.array(state, dtype=float)
        if state[k.OL_S_STARTED] == 0.0:
            ob = self.observer.augmented
            z = state[k.OL_S_XH:k.OL_S_XH + 5]
            rhs = z - ob.Gu * state[k.OL_S_UP] - ob.Gf * state[k.OL_S_FP]
            state[k.OL_S_XH:k.OL_S_XH + 5] = np.linalg.solve(ob.Phi, rhs)
        return super().linear_state(state)
