"""The discrete controller contract shared by the simulator and the runtime.

A controller is a frozen value (its gains and options).  Its state lives outside
it, in a float array the caller owns::

    state = ctrl.initial_state(position0, reference0)
    u = ctrl.step(state, measurement)      # updates state in place, returns Nm

:class:`ControllerSession` bundles the two for a fixed-rate loop.  Built-in
controllers carry a compiled kernel (``kind``, ``parameters()``) that the
compiled simulator inlines; a user's controller only needs ``Ts``,
``initial_state`` and ``step`` and runs in the Python simulator.
"""

from __future__ import annotations

import functools
import math
from abc import ABC, abstractmethod
from typing import ClassVar, Literal

import numpy as np

from .._core import validate as v
from .._core.errors import ParameterError
from ._measurement import M_SIZE, Measurement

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
    """Base of the built-in discrete controllers (frozen dataclasses).

    Subclasses define ``kind`` (kernel code), ``Ts``, ``velocity``,
    ``derivative_time_constant``, ``prefilter_time_constant`` and
    ``_pack()``/``_initial_state()``.
    """

    kind: ClassVar[int]
    state_size: ClassVar[int]
    reference_unit: ClassVar[str] = "rad"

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
        return (_COMPILED_STEP or compiled_step())(self.kind, self._packed, state, m)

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
        self._step = compiled_step()

    def step(self, measurement: Measurement | np.ndarray) -> float:
        """Torque command (Nm) for this sample's measurement."""
        if isinstance(measurement, Measurement):
            measurement = measurement.to_array(self._m)
        return self._step(self._kind, self._p, self.state, measurement)
