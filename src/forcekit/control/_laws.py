"""The force-control laws of chapters 2 and 5 as discrete controllers.

References
----------
Henriksson 2000, ch. 2 (compliance, impedance, direct force control, Fig 2.1),
eqs. (5.2)-(5.4) (impedance output and its P / PI regulation).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .._core import validate as v
from . import _layout as k
from ._controller import Controller, VelocitySource, check_limits
from ._equilibrium import impedance_equilibrium
from ._registry import register_kernel
from ._state_view import StateField
from ._tunable import Tunable, damping_tunable, gain_tunable, integral_time_tunable, stiffness_tunable

__all__ = ["ImpedanceController", "ComplianceController", "DirectForceController"]

_INF = math.inf


def _filtered_rate(law, states):
    # the filtered derivative the last step used: (e_k - xf_k)/Tf, slots [xf, e]
    return (states[..., 1 + law._xf] - states[..., law._xf]) / law.derivative_time_constant


def _derivative_fields(i_xf: int, signal: str, unit: str, rate_name: str, rate_doc: str) -> tuple[StateField, ...]:
    return (
        StateField(rate_name, f"{unit}/s", rate_doc, compute=_filtered_rate),
        StateField("derivative_filter", unit, f"State xf of the derivative filter s/(Tf s + 1) on the {signal}.",
                   slot=i_xf),
        StateField(f"previous_{signal.split()[-1]}", unit, f"The {signal} at the last sample.", slot=i_xf + 1),
    )


@register_kernel("impedance_step")
@dataclass(frozen=True)
class ImpedanceController(Controller):
    """Impedance control: P (5.3) or PI (5.4) regulation of the impedance output (5.2).

    ``yi = K (xr - x1) + D d(xr - x1)/dt - F`` and ``u = Kc (yi + (1/Ti) int yi)``,
    saturated at ``torque_limit`` with back-calculation anti-windup.

    Parameters
    ----------
    K : float
        Desired stiffness (N/rad); sets the stationary force, eqs. (5.5)-(5.6).
    D : float
        Desired damping (N s/rad); damps the transient.
    Kc : float
        Regulator gain (Nm/N).
    Ti : float
        Integral time (s); ``inf`` gives P control (5.3).
    Ts : float
        Sample period (s).
    torque_limit : float
        Saturation of the torque command (Nm).
    tracking_time : float, optional
        Anti-windup tracking time Tt (s); defaults to Ti.
    velocity : {'derivative', 'true'}
        'derivative': filtered derivative s/(Tf s + 1) of the position error, as
        the thesis' chapter 5; 'true': the plant's true velocity, as the analysis
        model (5.8)-(5.9).
    derivative_time_constant : float
        Tf of the derivative filter (s); the thesis used 0.01.
    prefilter_time_constant : float
        Time constant of a first-order reference prefilter (s); 0 for none.

    References
    ----------
    Henriksson 2000, eqs. (5.2)-(5.4); Appendix C, Fig C.1.
    """

    K: float
    D: float
    Kc: float = 0.02
    Ti: float = _INF
    Ts: float = 0.005
    torque_limit: float = _INF
    tracking_time: float | None = None
    velocity: VelocitySource = "derivative"
    derivative_time_constant: float = 0.01
    prefilter_time_constant: float = 0.0

    state_size = k.IMP_NS
    _state_names = ("integral", "derivative_filter", "previous_error", "reference_filtered")
    _xf = k.IMP_S_XF
    state_fields = (
        StateField("integrator", "Nm", "Integral term of the PI regulator (5.4), with back-calculation; "
                   "0 for P control.", slot=k.IMP_S_INT),
        *_derivative_fields(k.IMP_S_XF, "position error", "rad", "error_rate",
                            "Filtered derivative of the position error xr - x1 used at the last sample "
                            "(velocity='derivative')."),
        StateField("filtered_reference", "rad", "The prefiltered reference for the next sample "
                   "(prefilter_time_constant > 0; else the initial reference).", slot=k.IMP_S_RF),
    )

    def __post_init__(self) -> None:
        object.__setattr__(self, "K", v.nonnegative("ImpedanceController.K", self.K))
        object.__setattr__(self, "D", v.nonnegative("ImpedanceController.D", self.D))
        object.__setattr__(self, "Kc", v.positive("ImpedanceController.Kc", self.Kc))
        object.__setattr__(self, "Ti", v.positive("ImpedanceController.Ti", self.Ti, allow_inf=True))
        if self.tracking_time is not None:
            object.__setattr__(self, "tracking_time",
                               v.positive("ImpedanceController.tracking_time", self.tracking_time))
        self._check_common()

    @property
    def is_pi(self) -> bool:
        return math.isfinite(self.Ti)

    def tunable(self) -> dict[str, Tunable]:
        """K, D, Kc and Ti, the gains of (5.2)-(5.4); a change re-computes nothing."""
        return {t.name: t for t in (
            stiffness_tunable(self.K, "N/rad", "the desired stiffness of (5.2), the stationary force "
                              "per rad of deflection (5.6); a stiffness is positive"),
            damping_tunable(self.D, "N s/rad", "the desired damping of (5.2); damping is not negative"),
            gain_tunable("Kc", self.Kc, "Nm/N", "the regulator gain of (5.3)-(5.4); a gain of the "
                         "sign that closes the loop is positive"),
            integral_time_tunable("Ti", self.Ti, self.Ts, "the integral time of the PI regulation "
                                  "(5.4)"))}

    def parameters(self) -> np.ndarray:
        p = np.zeros(k.IMP_NP)
        tt = self.tracking_time if self.tracking_time is not None else self.Ti
        p[k.IMP_KC] = self.Kc
        p[k.IMP_INV_TI] = 1.0 / self.Ti if self.is_pi else 0.0
        # P control has no integrator to wind up, so no back-calculation
        p[k.IMP_AW] = self.Ts / tt if self.is_pi else 0.0
        p[k.IMP_K], p[k.IMP_D], p[k.IMP_UMAX], p[k.IMP_TS] = self.K, self.D, self.torque_limit, self.Ts
        (p[k.IMP_VEL_TRUE], p[k.IMP_AD], p[k.IMP_INV_TF],
         p[k.IMP_AP], p[k.IMP_INV_TP], p[k.IMP_HAS_PF]) = self._filter_terms()
        p[k.IMP_BD] = self._derivative_ramp_term()
        return p

    def equilibrium(self, *, contact, reference: float, surface: float):
        """Stationary ``(x_inf, F_inf)`` against ``contact`` (its ``k``) at ``surface``, eqs. (5.5)-(5.6)."""
        return impedance_equilibrium(self.K, contact.k, reference, surface)

    @classmethod
    def conformance_examples(cls) -> tuple[ImpedanceController, ...]:
        """Representative values for the conformance suite: P, PI with limits, prefilter, true velocity."""
        return (cls(K=5.0, D=1.0), cls(K=5.0, D=1.0, Ti=2.0, torque_limit=0.6),
                cls(K=5.0, D=1.0, Ti=0.5, prefilter_time_constant=0.05),
                cls(K=5.0, D=1.0, velocity="true"))

    def initial_state(self, position0: float, reference0: float) -> np.ndarray:
        s = np.zeros(k.IMP_NS)
        rf0 = position0 if self.prefilter_time_constant > 0 else reference0
        s[k.IMP_S_RF] = rf0
        s[k.IMP_S_XF] = s[k.IMP_S_EP] = rf0 - position0  # no derivative kick at start
        return s


@register_kernel("pd_step")
@dataclass(frozen=True)
class ComplianceController(Controller):
    """Compliance (stiffness) control: low-gain PD position control, no force feedback.

    ``u = K (xr - x1) - D w1``, with w1 the filtered derivative of the measured
    position (or the true velocity); the contact force acts as a load disturbance.

    Parameters
    ----------
    K : float
        Position gain (Nm/rad): the servo stiffness.
    D : float
        Velocity gain (Nm s/rad).
    Ts, torque_limit, velocity, derivative_time_constant, prefilter_time_constant
        As for :class:`ImpedanceController`.

    References
    ----------
    Henriksson 2000, sec. 2.1.
    """

    K: float
    D: float
    Ts: float = 0.005
    torque_limit: float = _INF
    velocity: VelocitySource = "derivative"
    derivative_time_constant: float = 0.01
    prefilter_time_constant: float = 0.0

    state_size = k.PD_NS
    _state_names = ("derivative_filter", "previous_position", "reference_filtered")
    _reads = ("position[0]", "reference[0]")
    _xf = k.PD_S_XF
    state_fields = (
        *_derivative_fields(k.PD_S_XF, "measured position", "rad", "velocity_estimate",
                            "Motor velocity estimate used at the last sample: the filtered derivative of "
                            "the measured position (velocity='derivative')."),
        StateField("filtered_reference", "rad", "The prefiltered reference for the next sample "
                   "(prefilter_time_constant > 0; else the initial reference).", slot=k.PD_S_RF),
    )

    @classmethod
    def conformance_examples(cls) -> tuple[ComplianceController, ...]:
        """Representative values for the conformance suite."""
        return (cls(K=0.2, D=0.02), cls(K=0.2, D=0.02, torque_limit=0.6, prefilter_time_constant=0.4),
                cls(K=0.2, D=0.02, velocity="true"))

    def tunable(self) -> dict[str, Tunable]:
        """K and D, the PD servo's gains; a change re-computes nothing."""
        return {t.name: t for t in (
            stiffness_tunable(self.K, "Nm/rad", "the servo stiffness; a stiffness is positive"),
            damping_tunable(self.D, "Nm s/rad", "the velocity gain; damping is not negative"))}

    def __post_init__(self) -> None:
        object.__setattr__(self, "K", v.nonnegative("ComplianceController.K", self.K))
        object.__setattr__(self, "D", v.nonnegative("ComplianceController.D", self.D))
        self._check_common()

    def parameters(self) -> np.ndarray:
        p = np.zeros(k.PD_NP)
        p[k.PD_KP], p[k.PD_KD], p[k.PD_UMAX] = self.K, self.D, self.torque_limit
        vt, ad, itf, ap, _, haspf = self._filter_terms()
        p[k.PD_VEL_TRUE], p[k.PD_AD], p[k.PD_INV_TF], p[k.PD_AP], p[k.PD_HAS_PF] = vt, ad, itf, ap, haspf
        p[k.PD_BD] = self._derivative_ramp_term()
        return p

    def initial_state(self, position0: float, reference0: float) -> np.ndarray:
        s = np.zeros(k.PD_NS)
        s[k.PD_S_XF] = s[k.PD_S_EP] = position0  # filter at rest: no derivative kick
        s[k.PD_S_RF] = position0 if self.prefilter_time_constant > 0 else reference0
        return s


@register_kernel("direct_force_step")
@dataclass(frozen=True)
class DirectForceController(Controller):
    """Direct force control: outer PI force loop around an inner PD position loop.

    ``q_ref = q0 + Kf (e + (1/Tif) int e)`` with ``e = F_ref - F``, limited to
    ``position_limits`` with back-calculation; ``u = Kp (q_ref - q) - Kd w``,
    saturated, the outer integrator frozen while the torque saturates in the
    direction it would push.  The reference is the force (N).

    Parameters
    ----------
    force_gain : float
        Kf (rad/N).
    force_integral_time : float
        Tif (s).
    position_gain : float
        Kp of the inner loop (Nm/rad).
    velocity_gain : float
        Kd of the inner loop (Nm s/rad).
    position_limits : (float, float)
        Range of the position reference (rad) relative to nothing: absolute.
    tracking_time : float, optional
        Anti-windup tracking time of the outer loop (s); defaults to Tif.
    Ts, torque_limit, velocity, derivative_time_constant, prefilter_time_constant
        As for :class:`ImpedanceController`; the prefilter acts on the force reference.

    References
    ----------
    Henriksson 2000, sec. 2.3 and Fig 2.1; Appendix C, Fig C.2.
    """

    force_gain: float
    force_integral_time: float
    position_gain: float
    velocity_gain: float
    Ts: float = 0.005
    torque_limit: float = _INF
    position_limits: tuple[float, float] = (-_INF, _INF)
    tracking_time: float | None = None
    velocity: VelocitySource = "derivative"
    derivative_time_constant: float = 0.01
    prefilter_time_constant: float = 0.0

    state_size = k.DF_NS
    reference_unit = "N"
    _state_names = ("force_integral", "derivative_filter", "previous_position",
                    "reference_filtered", "position_offset", "position_reference")
    _xf = k.DF_S_XF
    state_fields = (
        StateField("integrator", "rad", "Integral term of the outer PI force loop (a position), with "
                   "back-calculation and conditional integration.", slot=k.DF_S_INT),
        *_derivative_fields(k.DF_S_XF, "measured position", "rad", "velocity_estimate",
                            "Motor velocity estimate used at the last sample: the filtered derivative of "
                            "the measured position (velocity='derivative')."),
        StateField("filtered_reference", "N", "The prefiltered force reference for the next sample "
                   "(prefilter_time_constant > 0; else the initial reference).", slot=k.DF_S_RF),
        StateField("position_offset", "rad", "q0: the start position the outer loop adds to.", slot=k.DF_S_Q0),
        StateField("position_reference", "rad", "The limited position reference q_ref the inner PD loop "
                   "tracked at the last sample.", slot=k.DF_S_QREF),
    )

    @classmethod
    def conformance_examples(cls) -> tuple[DirectForceController, ...]:
        """Representative values for the conformance suite."""
        return (cls(0.2, 0.1, 1.0, 0.05), cls(0.2, 0.1, 1.0, 0.05, torque_limit=0.6, position_limits=(-50, 50)),
                cls(0.2, math.inf, 1.0, 0.05, prefilter_time_constant=0.05),
                cls(0.2, 0.1, 1.0, 0.05, velocity="true"))

    def tunable(self) -> dict[str, Tunable]:
        """The outer PI force loop's and the inner PD loop's gains; a change re-computes nothing."""
        return {t.name: t for t in (
            gain_tunable("force_gain", self.force_gain, "rad/N", "Kf of the outer PI force loop; "
                         "a gain of the sign that closes the loop is positive"),
            integral_time_tunable("force_integral_time", self.force_integral_time, self.Ts,
                                  "Tif of the outer PI force loop"),
            gain_tunable("position_gain", self.position_gain, "Nm/rad", "Kp of the inner PD loop; "
                         "a gain of the sign that closes the loop is positive"),
            Tunable("velocity_gain", "Nm s/rad", self.velocity_gain, 0.0, _INF,
                    "Kd of the inner PD loop; damping is not negative"))}

    def __post_init__(self) -> None:
        n = "DirectForceController"
        object.__setattr__(self, "force_gain", v.positive(f"{n}.force_gain", self.force_gain))
        object.__setattr__(self, "force_integral_time",
                           v.positive(f"{n}.force_integral_time", self.force_integral_time, allow_inf=True))
        object.__setattr__(self, "position_gain", v.positive(f"{n}.position_gain", self.position_gain))
        object.__setattr__(self, "velocity_gain", v.nonnegative(f"{n}.velocity_gain", self.velocity_gain))
        object.__setattr__(self, "position_limits", check_limits(f"{n}.position_limits", self.position_limits))
        if self.tracking_time is not None:
            object.__setattr__(self, "tracking_time", v.positive(f"{n}.tracking_time", self.tracking_time))
        self._check_common()

    def parameters(self) -> np.ndarray:
        p = np.zeros(k.DF_NP)
        tif = self.force_integral_time
        tt = self.tracking_time if self.tracking_time is not None else tif
        p[k.DF_KF] = self.force_gain
        p[k.DF_INV_TI] = 0.0 if math.isinf(tif) else 1.0 / tif
        p[k.DF_AW] = 0.0 if math.isinf(tt) else self.Ts / tt
        p[k.DF_QMIN], p[k.DF_QMAX] = self.position_limits
        p[k.DF_KP], p[k.DF_KD], p[k.DF_UMAX], p[k.DF_TS] = (
            self.position_gain, self.velocity_gain, self.torque_limit, self.Ts)
        vt, ad, itf, ap, _, haspf = self._filter_terms()
        p[k.DF_VEL_TRUE], p[k.DF_AD], p[k.DF_INV_TF], p[k.DF_AP], p[k.DF_HAS_PF] = vt, ad, itf, ap, haspf
        p[k.DF_BD] = self._derivative_ramp_term()
        return p

    def initial_state(self, position0: float, reference0: float) -> np.ndarray:
        s = np.zeros(k.DF_NS)
        s[k.DF_S_XF] = s[k.DF_S_EP] = position0
        s[k.DF_S_RF] = 0.0 if self.prefilter_time_constant > 0 else reference0
        s[k.DF_S_Q0] = position0
        s[k.DF_S_QREF] = position0
        return s
