"""Controller design: the discrete force-control laws and their contract."""

from ._controller import Controller, ControllerSession, check_limits
from ._registry import USER_KIND, KernelEntry, kernel_entry, register_kernel, registered_laws
from ._state_view import StateField, StateView
from ._tunable import Tunable, redesign_feedback
from ._laws import ComplianceController, DirectForceController, ImpedanceController
from ._equilibrium import impedance_equilibrium
from ._lqr import StateFeedbackDesign, lqr_design
from ._measurement import Command, Measurement, Wrench
from ._independent import Independent
from ._signals import STATE_NAMES, SignalLayout, put_joint, put_time, put_true_state, put_wrench
from ._observer import (
    ObserverDesign,
    butterworth_observer,
    butterworth_poles,
    kalman_observer,
    place_observer,
)
from ._observer_laws import (
    ObserverComplianceController,
    ObserverDirectForceController,
    ObserverImpedanceController,
    ObserverIntegralImpedanceController,
    StationaryForm,
    load_compensation,
)
from ._load_observer import LoadObserverDesign, load_observer
from ._compensation import (
    Compensated,
    FrictionCompensation,
    ResolverCompensation,
    correct_position,
)

__all__ = [
    "Controller",
    "ControllerSession",
    "check_limits",
    "register_kernel",
    "registered_laws",
    "kernel_entry",
    "KernelEntry",
    "USER_KIND",
    "StateField",
    "StateView",
    "Tunable",
    "redesign_feedback",
    "StationaryForm",
    "Measurement",
    "Command",
    "Wrench",
    "Independent",
    "SignalLayout",
    "STATE_NAMES",
    "put_time",
    "put_joint",
    "put_true_state",
    "put_wrench",
    "ImpedanceController",
    "ComplianceController",
    "DirectForceController",
    "impedance_equilibrium",
    "StateFeedbackDesign",
    "lqr_design",
    "ObserverDesign",
    "butterworth_poles",
    "place_observer",
    "butterworth_observer",
    "kalman_observer",
    "ObserverImpedanceController",
    "ObserverComplianceController",
    "ObserverDirectForceController",
    "ObserverIntegralImpedanceController",
    "LoadObserverDesign",
    "load_observer",
    "load_compensation",
    "Compensated",
    "ResolverCompensation",
    "FrictionCompensation",
    "correct_position",
]

from ._tuning import TuningResult, dominant_damping_ratio, tune_weights  # noqa: E402

__all__ += ["TuningResult", "tune_weights", "dominant_damping_ratio"]

# wrench sensing: bias/tare, tool gravity, low-pass, sensor -> tool -> base
from ._wrench import (  # noqa: E402
    GRAVITY,
    WrenchProcessing,
    rotate_wrench,
    shift_wrench,
    tool_gravity_wrench,
)

__all__ += ["WrenchProcessing", "rotate_wrench", "shift_wrench", "tool_gravity_wrench", "GRAVITY"]
