"""The discrete controller contract shared by the simulator and the runtime.

A controller is a frozen value (its gains and options).  Its state lives outside
it, in a float array the caller owns::

    state = ctrl.initial_state(position0, reference0)
    u = ctrl.step(state, measurement)      # updates state in place, returns Nm
    ctrl.state_view(state).integrator      # its state, by name and unit

The contract (:class:`Controller`):

* ``Ts`` (s); ``reads`` and ``writes``: the measurement channels it reads
  (:attr:`SignalLayout.labels <forcekit.control.SignalLayout.labels>`) and the
  commands it writes (``torque[0]``, Nm);
* ``initial_state(position0, reference0)`` and ``step(state, measurement)``;
* ``state_view(state)``: named, documented fields instead of slot numbers;
* ``reference_unit`` (``"rad"`` or ``"N"``), ``uses_true_state``, ``has_observer``;
* ``equilibrium(...)`` where the law has a closed-form rest point (None otherwise).

A law class that registers a kernel (:func:`~forcekit.control.register_kernel`)
runs in the compiled simulator too; its packed ``parameters()`` are the
kernel's ``p``.  :class:`ControllerSession` bundles a law and its state for a
fixed-rate loop.  A user's object with only ``Ts``, ``initial_state`` and
``step`` (and no kernel) runs in the Python simulator and the runtime loop.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from abc import ABC, abstractmethod
from typing import Any, ClassVar, Literal

import numpy as np

from .._core import validate as v
from .._core.errors import ParameterError
from ._measurement import M_SIZE, Measurement
from ._registry import USER_KIND, kernel_entry
from ._signals import SignalLayout
from ._state_view import StateField, StateView
from ._tunable import Tunable, check_parameter_values

__all__ = ["Controller", "ControllerSession", "VelocitySource", "check_limits"]

VelocitySource = Literal["derivative", "true"]


def check_limits(name: str, limits) -> tuple[float, float]:
    """A (low, high) pair with low < high (either may be infinite)."""
    try:
        lo, hi = (v.real(name, x, allow_inf=True) for x in limits)
    except (TypeError, ValueError):
        raise ParameterError(f"{name} = {limits!r}: expected (low, high)") from None
    if not lo < hi:
        raise ParameterError(f"{name} = {(lo, hi)}: expected low < high")
    return lo, hi


_COMPILED_STEP = None


def compiled_step():
    """The compiled ``controller_step`` kernel, imported on first use.

    Building a law needs only its slot layout (:mod:`forcekit.control._layout`);
    Numba and the compiled kernels load when a law is first stepped, so that
    reading or refusing a scenario file stays fast.
    """
    global _COMPILED_STEP
    if _COMPILED_STEP is None:
        from ._kernels import controller_step

        _COMPILED_STEP = controller_step
    return _COMPILED_STEP


class Controller(ABC):
    """The controller contract, and the base of the built-in laws (frozen dataclasses).

    A subclass defines ``Ts`` (s), ``state_size``, ``parameters()`` (the packed
    ``p`` of its kernel), ``initial_state()``, its ``state_fields`` and the
    channels it reads (``_reads``); it registers its kernel with
    :func:`~forcekit.control.register_kernel`.  :meth:`step` then calls the
    kernel: the compiled one for a built-in law, the plain Python function for a
    user's kernel (which the compiled engine compiles itself).

    Attributes
    ----------
    Ts : float
        Sample period (s).
    state_size : int
        Length of the state vector.
    reference_unit : {'rad', 'N'}
        Unit of the reference the law tracks: a position or a force.
    has_observer : bool
        True for the laws of chapter 6, which estimate the plant state with an
        observer (6.3) (their views have ``observer_state``).
    state_fields : tuple of StateField
        The named fields of the state (:meth:`state_view`).
    """

    state_size: ClassVar[int]
    reference_unit: ClassVar[str] = "rad"
    has_observer: ClassVar[bool] = False
    state_fields: ClassVar[tuple[StateField, ...]] = ()
    #: the measurement channels the law reads besides the true state (one joint)
    _reads: ClassVar[tuple[str, ...]] = ("position[0]", "force[0]", "reference[0]")
    #: the true-state channels it reads with ``velocity='true'``
    _true_state_reads: ClassVar[tuple[str, ...]] = ("w1[0]",)

    # --- shared validation --------------------------------------------------
    def _check_common(self) -> None:
        name = type(self).__name__
        object.__setattr__(self, "Ts", v.positive(f"{name}.Ts", self.Ts))
        object.__setattr__(self, "torque_limit", v.positive(f"{name}.torque_limit", self.torque_limit, allow_inf=True))
        if self.velocity not in ("derivative", "true"):
            raise ParameterError(f"{name}.velocity = {self.velocity!r}: expected 'derivative' or 'true'")
        object.__setattr__(self, "derivative_time_constant",
                           v.positive(f"{name}.derivative_time_constant", self.derivative_time_constant))
        object.__setattr__(self, "prefilter_time_constant",
                           v.nonnegative(f"{name}.prefilter_time_constant", self.prefilter_time_constant))

    def _filter_terms(self) -> tuple[float, float, float, float, float, float]:
        """(vel_true, a_d, 1/Tf, a_p, 1/Tp, has_prefilter) packed for the kernels."""
        tf, tp = self.derivative_time_constant, self.prefilter_time_constant
        has_pf = tp > 0
        return (
            1.0 if self.velocity == "true" else 0.0,
            math.exp(-self.Ts / tf),
            1.0 / tf,
            math.exp(-self.Ts / tp) if has_pf else 0.0,
            1.0 / tp if has_pf else 0.0,
            1.0 if has_pf else 0.0,
        )

    def _derivative_ramp_term(self) -> float:
        """b = 1 - (Tf/Ts)(1 - a) of the ramp-invariant filtered derivative."""
        tf = self.derivative_time_constant
        return 1.0 - (tf / self.Ts) * (1.0 - math.exp(-self.Ts / tf))

    @property
    def uses_true_state(self) -> bool:
        """True if the law reads the plant's true state (analysis comparisons only)."""
        return getattr(self, "velocity", None) == "true"

    # --- the contract -------------------------------------------------------
    @property
    def reads(self) -> tuple[str, ...]:
        """The measurement channels the law reads (labels of :class:`SignalLayout`)."""
        return self._reads + (self._true_state_reads if self.uses_true_state else ())

    @property
    def writes(self) -> tuple[str, ...]:
        """The commands the law writes: the motor torque (Nm)."""
        return ("torque[0]",)

    @property
    def layout(self) -> SignalLayout:
        """The measurement layout the law reads (one joint, no wrench)."""
        return SignalLayout()

    @property
    def kind(self) -> int:
        """The compiled loop's dispatch code, assigned by the registry (for engines only)."""
        entry = kernel_entry(self)
        if entry is None:
            raise ParameterError(f"{type(self).__name__}: no kernel is registered for it "
                                 "(forcekit.control.register_kernel)")
        return entry.kind

    @property
    def has_kernel(self) -> bool:
        """True if a compiled kernel is registered for the law (it runs in the compiled engine)."""
        return kernel_entry(self) is not None

    def state_view(self, state: np.ndarray) -> StateView:
        """The state's named fields (``state`` one state, or ``(N, state_size)`` of them).

        >>> law.state_view(state).integrator            # doctest: +SKIP
        """
        return StateView(self, state, self.state_fields)

    def equilibrium(self, *, contact, reference: float, surface: float):
        """The closed-form rest point ``(x_inf, F_inf)`` against a spring surface, or None.

        Only chapter-5 impedance control has one here, eqs. (5.5)-(5.6); the
        observer laws' rest points need the plant
        (:func:`forcekit.analysis.observer_loop_equilibrium`).
        """
        return None

    def law_at(self, t: float) -> Controller:
        """The law in effect at time ``t`` (s): itself, unless it switches form in time."""
        return self

    def designed_gains(self) -> dict[str, float]:
        """The gains derived from the law's design, by name (none for the chapter-5 laws)."""
        return {}

    # --- run-time parameters (the thesis' L1-L5) ---------------------------
    def tunable(self) -> dict[str, Tunable]:
        """The parameters that may change while the law runs: name -> :class:`Tunable`
        (unit, value, safe range, what a change re-computes).  None for a law that
        does not list any."""
        return {}

    def with_parameters(self, **values: float) -> Controller:
        """A new law with ``values`` (names of :meth:`tunable`), validated.

        Raises
        ------
        ParameterError
            An unknown name (the message lists the law's tunable ones), or a value
            outside its safe range (the message names the range).
        """
        checked = check_parameter_values(type(self).__name__, self.tunable(), values)
        return self._with_checked(checked) if checked else self

    def _with_checked(self, values: dict[str, float]) -> Controller:
        # the law's fields are the parameters: a new frozen value, validated by __post_init__
        return dataclasses.replace(self, **values)

    def step_packed(self, p: np.ndarray, state: np.ndarray, measurement: np.ndarray) -> float:
        """As :meth:`step`, with the packed kernel parameters ``p`` in place of the law's own.

        For a fixed-rate loop that moves the parameters between two values of
        this law over a few samples (a bumpless ramp,
        :class:`forcekit.runtime.ParameterChannel`); ``p`` has the layout of
        :meth:`parameters`.
        """
        kind, user = self._kernel
        if user is not None:
            return float(user(p, state, measurement))
        return (_COMPILED_STEP or compiled_step())(kind, p, state, measurement)

    @abstractmethod
    def parameters(self) -> np.ndarray:
        """The packed parameter vector of the compiled kernel."""

    @abstractmethod
    def initial_state(self, position0: float, reference0: float) -> np.ndarray:
        """A fresh state for a start at motor position ``position0`` (rad)."""

    @functools.cached_property
    def _packed(self) -> np.ndarray:
        # the value is immutable, so its kernel parameters are packed once
        p = self.parameters()
        p.setflags(write=False)
        return p

    def step(self, state: np.ndarray, measurement: Measurement | np.ndarray) -> float:
        """One sample: update ``state`` in place and return the torque command (Nm)."""
        m = measurement.to_array() if isinstance(measurement, Measurement) else measurement
        kind, user = self._kernel
        if user is not None:
            return float(user(self._packed, state, m))
        return (_COMPILED_STEP or compiled_step())(kind, self._packed, state, m)

    @functools.cached_property
    def _kernel(self) -> tuple[int, Any]:
        # (dispatch code, the user's Python kernel or None), looked up once per value
        kind = self.kind
        return kind, (kernel_entry(self).kernel if kind == USER_KIND else None)

    def session(self, position0: float, reference0: float = 0.0) -> ControllerSession:
        """A stateful stepper for a fixed-rate loop."""
        return ControllerSession(self, position0, reference0)

    # --- the linear part, exported -----------------------------------------
    # Controller-state slots that are logic, not dynamics (held at these values
    # in the linear part); and a name for every slot.
    _logic_states: ClassVar[dict[int, float]] = {}
    _state_names: ClassVar[tuple[str, ...]] = ()

    def to_statespace(self):
        """The law's linear part as a discrete-time :class:`control.StateSpace` (dt = Ts).

        Inputs ``position_measured`` (rad), ``force_measured`` (N) and
        ``reference`` (rad, or N for the force laws), plus ``motor_velocity``
        (rad/s) with ``velocity='true'``; output ``torque`` (Nm).  It equals
        :meth:`step` while nothing saturates (torque and position-reference
        limits are left out); an impedance law with a ``switch_time`` is
        exported after the switch.  Start it from :meth:`linear_state`.
        """
        import control

        from ._export import linear_part

        A, B, C, D, keep, inputs = linear_part(self)
        states = [self._state_names[j] if j < len(self._state_names) else f"s[{j}]" for j in keep]
        return control.ss(A, B, C, D, dt=self.Ts, inputs=inputs, outputs=["torque"], states=states)

    def linear_state(self, state: np.ndarray) -> np.ndarray:
        """The state of :meth:`to_statespace` that continues from a controller state."""
        from ._export import linear_part

        keep = linear_part(self)[4]
        return np.asarray(state, dtype=float)[keep].copy()


class ControllerSession:
    """A controller with its state, stepped once per sample by a fixed-rate loop.

    The parameter vector and the measurement buffer are built once, so a step
    allocates nothing but the returned float.
    """

    __slots__ = ("controller", "state", "_p", "_m", "_kind", "_step")

    def __init__(self, controller: Controller, position0: float, reference0: float = 0.0) -> None:
        self.controller = controller
        self.state = controller.initial_state(position0, reference0)
        self._p = controller.parameters()
        self._m = np.empty(M_SIZE)
        self._kind = controller.kind
        if self._kind == USER_KIND:
            kernel = kernel_entry(controller).kernel
            self._step = lambda _kind, p, s, m: float(kernel(p, s, m))
        else:
            self._step = compiled_step()

    def step(self, measurement: Measurement | np.ndarray) -> float:
        """Torque command (Nm) for this sample's measurement."""
        if isinstance(measurement, Measurement):
            measurement = measurement.to_array(self._m)
        return self._step(self._kind, self._p, self.state, measurement)
