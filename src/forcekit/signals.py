"""Time signals: references, surface positions and external forces.

Every signal is a frozen value with ``value(t)`` and ``derivative(t)``, both
vectorised over an array of times (s).  The simulator samples them on its grid,
so a signal never needs to know about sample periods.

Wherever a signal is accepted (reference, surface, external force), so are a
number, samples with their times ``(t, values)`` (an :class:`Interpolated`
signal, linear between the samples) and a function ``f(t) -> float`` (a
:class:`Function`); see :func:`as_signal`.

References
----------
Henriksson 2000, Fig 5.6 (a tilted screen makes the surface position vary while
a circle is drawn) and Fig 6.9 (force-reference steps).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Literal, Protocol, runtime_checkable

import numpy as np

from ._core import validate as v
from ._core.errors import ParameterError

__all__ = ["Signal", "Constant", "Steps", "Sinusoid", "Table", "Interpolated", "Function",
           "as_signal", "describe"]


@runtime_checkable
class Signal(Protocol):
    """Anything with vectorised ``value(t)`` and ``derivative(t)``."""

    def value(self, t: np.ndarray) -> np.ndarray: ...

    def derivative(self, t: np.ndarray) -> np.ndarray: ...


@dataclass(frozen=True)
class Constant:
    """A constant signal."""

    level: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "level", v.real("Constant.level", self.level, allow_inf=True))

    def value(self, t: np.ndarray) -> np.ndarray:
        return np.full(np.shape(t), self.level)

    def derivative(self, t: np.ndarray) -> np.ndarray:
        return np.zeros(np.shape(t))


@dataclass(frozen=True)
class Steps:
    """Piecewise constant: ``initial`` before ``times[0]``, then ``values[i]`` from ``times[i]``.

    Parameters
    ----------
    initial : float
        Value before the first step.
    times : tuple of float
        Strictly increasing step times (s).
    values : tuple of float
        Value taken at each step time.
    """

    initial: float
    times: tuple[float, ...] = ()
    values: tuple[float, ...] = ()

    def __post_init__(self) -> None:
        object.__setattr__(self, "initial", v.real("Steps.initial", self.initial))
        times = tuple(v.real(f"Steps.times[{i}]", x) for i, x in enumerate(self.times))
        values = tuple(v.real(f"Steps.values[{i}]", x) for i, x in enumerate(self.values))
        if len(times) != len(values):
            raise ParameterError(
                f"Steps.values has {len(values)} entries: expected one per step time ({len(times)})"
            )
        if any(b <= a for a, b in zip(times, times[1:])):
            raise ParameterError(f"Steps.times = {times}: expected strictly increasing times")
        object.__setattr__(self, "times", times)
        object.__setattr__(self, "values", values)

    def value(self, t: np.ndarray) -> np.ndarray:
        levels = np.array((self.initial, *self.values))
        # side="right": the new value holds from the step time itself
        return levels[np.searchsorted(np.array(self.times), np.asarray(t, float), side="right")]

    def derivative(self, t: np.ndarray) -> np.ndarray:
        return np.zeros(np.shape(t))


@dataclass(frozen=True)
class Sinusoid:
    """``mean + amplitude * sin(2 pi (t - start) / period + phase)`` from ``start`` on.

    Before ``start`` the signal holds its value at ``start``.  With the surface
    position as signal this is the tilted screen of Henriksson 2000, Fig 5.6:
    drawing a circle of period ``period`` on a screen tilted with respect to the
    joint moves the contact point sinusoidally.
    """

    mean: float
    amplitude: float
    period: float
    phase: float = 0.0
    start: float = 0.0

    def __post_init__(self) -> None:
        for name in ("mean", "amplitude", "phase", "start"):
            object.__setattr__(self, name, v.real(f"Sinusoid.{name}", getattr(self, name)))
        object.__setattr__(self, "period", v.positive("Sinusoid.period", self.period))

    def _angle(self, t: np.ndarray) -> np.ndarray:
        tau = np.maximum(np.asarray(t, float) - self.start, 0.0)
        return 2.0 * math.pi * tau / self.period + self.phase

    def value(self, t: np.ndarray) -> np.ndarray:
        return self.mean + self.amplitude * np.sin(self._angle(t))

    def derivative(self, t: np.ndarray) -> np.ndarray:
        active = np.asarray(t, float) >= self.start
        omega = 2.0 * math.pi / self.period
        return np.where(active, self.amplitude * omega * np.cos(self._angle(t)), 0.0)


@dataclass(frozen=True)
class Table:
    """Linear interpolation in a table ``(times, values)``, held constant outside it."""

    times: tuple[float, ...]
    values: tuple[float, ...]

    def __post_init__(self) -> None:
        times = np.asarray(self.times, float)
        values = np.asarray(self.values, float)
        if times.ndim != 1 or times.shape != values.shape or times.size < 2:
            raise ParameterError(
                f"Table: times and values have shapes {times.shape} and {values.shape}: "
                "expected two 1-D sequences of equal length >= 2"
            )
        if not (np.all(np.isfinite(times)) and np.all(np.isfinite(values))):
            raise ParameterError("Table: expected finite times and values")
        if np.any(np.diff(times) <= 0):
            raise ParameterError("Table.times: expected strictly increasing times")
        object.__setattr__(self, "times", tuple(times.tolist()))
        object.__setattr__(self, "values", tuple(values.tolist()))

    def value(self, t: np.ndarray) -> np.ndarray:
        return np.interp(np.asarray(t, float), self.times, self.values)

    def derivative(self, t: np.ndarray) -> np.ndarray:
        return _linear_slopes(np.array(self.times), np.array(self.values), t)


def _linear_slopes(times: np.ndarray, values: np.ndarray, t: np.ndarray) -> np.ndarray:
    """The slope of the linear interpolation of (times, values) at t; 0 outside the table."""
    slopes = np.diff(values) / np.diff(times)
    i = np.searchsorted(times, np.asarray(t, float), side="right") - 1
    inside = (i >= 0) & (i < slopes.size)
    return np.where(inside, slopes[np.clip(i, 0, slopes.size - 1)], 0.0)


def describe(value: Any) -> str:
    """A short text for ``value`` in an error message: arrays by shape and dtype, never whole."""
    if isinstance(value, np.ndarray):
        if value.ndim <= 1 and value.size <= 8:
            return repr(value.tolist())
        return f"<array of shape {value.shape}, dtype {value.dtype}>"
    if isinstance(value, (list, tuple)):
        if len(value) > 8 or any(isinstance(x, (list, tuple, np.ndarray)) for x in value):
            parts = ", ".join(describe(x) for x in value[:2]) + (", ..." if len(value) > 2 else "")
            return f"<{type(value).__name__} of {len(value)} items: {parts}>"
    text = repr(value)
    return text if len(text) <= 80 else text[:77] + "..."


@dataclass(frozen=True, eq=False, repr=False)
class Interpolated:
    """Samples ``values[i]`` at ``times[i]``, read between them by ``hold``.

    ``hold = 'linear'`` (the default) interpolates linearly between the samples,
    as :class:`Table`; ``'zoh'`` holds ``values[i]`` on ``[times[i], times[i+1])``.
    Before the first and after the last sample the end values hold.

    Linear is the default because a tabulated reference, surface or force is
    usually a sampled continuous signal, read by the simulator on its own grid
    (the controller period, the internal step), not at the table's times: linear
    interpolation keeps it continuous, gives the surface a velocity for the
    contact's damper, and does not delay it by up to one table period as a hold
    would.  Use ``'zoh'`` for a signal that really is piecewise constant (a
    logged command), or :class:`Steps`.

    Parameters
    ----------
    times : array_like, shape (N,)
        Strictly increasing, finite times (s), N >= 1.
    values : array_like, shape (N,)
        Finite values, one per time.
    hold : {'linear', 'zoh'}
        How the signal is read between samples.
    """

    times: np.ndarray
    values: np.ndarray
    hold: Literal["linear", "zoh"] = "linear"

    def __post_init__(self) -> None:
        try:
            times = np.array(self.times, dtype=float)
            values = np.array(self.values, dtype=float)
        except (TypeError, ValueError):
            raise ParameterError(
                f"Interpolated: times = {describe(self.times)}, values = {describe(self.values)}: "
                "expected two numeric 1-D arrays") from None
        if times.ndim != 1 or times.shape != values.shape or times.size < 1:
            raise ParameterError(
                f"Interpolated: times {describe(times)} and values {describe(values)}: "
                "expected two 1-D arrays of equal length >= 1")
        for what, arr in (("times", times), ("values", values)):
            bad = np.flatnonzero(~np.isfinite(arr))
            if bad.size:
                raise ParameterError(f"Interpolated.{what}[{bad[0]}] = {float(arr[bad[0]])!r} ({bad.size} "
                                     f"non-finite of {arr.size}): expected finite {what}")
        steps = np.flatnonzero(np.diff(times) <= 0)
        if steps.size:
            i = int(steps[0])
            raise ParameterError(f"Interpolated.times[{i + 1}] = {float(times[i + 1])!r} after "
                                 f"{float(times[i])!r}: expected strictly increasing times")
        if self.hold not in ("linear", "zoh"):
            raise ParameterError(f"Interpolated.hold = {self.hold!r}: expected 'linear' or 'zoh'")
        times.setflags(write=False)
        values.setflags(write=False)
        object.__setattr__(self, "times", times)
        object.__setattr__(self, "values", values)

    def __repr__(self) -> str:
        span = f"{self.times[0]:g} to {self.times[-1]:g} s"
        return f"Interpolated(<{self.times.size} samples, {span}>, hold={self.hold!r})"

    def _index(self, t: np.ndarray) -> np.ndarray:
        i = np.searchsorted(self.times, np.asarray(t, float), side="right") - 1
        return np.clip(i, 0, self.times.size - 1)

    def value(self, t: np.ndarray) -> np.ndarray:
        if self.hold == "zoh":
            return self.values[self._index(t)]
        return np.interp(np.asarray(t, float), self.times, self.values)

    def derivative(self, t: np.ndarray) -> np.ndarray:
        if self.hold == "zoh" or self.times.size < 2:
            return np.zeros(np.shape(t))
        return _linear_slopes(self.times, self.values, t)


@dataclass(frozen=True, eq=False)
class Function:
    """A signal from a Python function ``f(t) -> float`` (t in s).

    ``f`` is called once per time with a float (it need not accept arrays); a
    value that is not a finite real number is an error naming the time.  The
    derivative is ``derivative(t)`` when given, else the central difference
    ``(f(t + h) - f(t - h)) / 2h`` with ``h = 1e-6 max(1, |t|)`` s (used only for
    a surface's velocity, where the contact has damping).

    Parameters
    ----------
    f : callable
        The signal's value at a time.
    derivative_function : callable, optional
        Its time derivative.
    name : str
        What the signal is (named in error messages).
    """

    f: Callable[[float], float]
    derivative_function: Callable[[float], float] | None = None
    name: str = "signal"

    def __post_init__(self) -> None:
        for what in ("f", "derivative_function"):
            g = getattr(self, what)
            if what == "f" and not callable(g) or g is not None and not callable(g):
                raise ParameterError(f"Function.{what} = {describe(g)}: expected a function f(t) -> float")

    def _call(self, g: Callable[[float], float], t: np.ndarray, what: str) -> np.ndarray:
        t = np.asarray(t, float)
        out = np.empty(t.shape)
        flat = out.reshape(-1)
        for i, ti in enumerate(t.reshape(-1).tolist()):
            try:
                y = float(g(ti))
            except Exception as exc:  # the user's function: report where it failed
                raise ParameterError(
                    f"{self.name}: the {what} raised {type(exc).__name__} ({exc}) at t = {ti:g} s: "
                    "expected a function f(t) -> float") from exc
            if not math.isfinite(y):
                raise ParameterError(f"{self.name}: the {what} returned {y!r} at t = {ti:g} s: "
                                     "expected a finite number")
            flat[i] = y
        return out

    def value(self, t: np.ndarray) -> np.ndarray:
        return self._call(self.f, t, "function")

    def derivative(self, t: np.ndarray) -> np.ndarray:
        if self.derivative_function is not None:
            return self._call(self.derivative_function, t, "derivative")
        t = np.asarray(t, float)
        h = 1e-6 * np.maximum(1.0, np.abs(t))
        return (self.value(t + h) - self.value(t - h)) / (2.0 * h)


def _is_samples(value: Any) -> bool:
    """True for a pair (t, values) of two 1-D sequences."""
    if not isinstance(value, (tuple, list)) or len(value) != 2:
        return False
    return all(isinstance(x, (np.ndarray, list, tuple)) and np.ndim(x) == 1 for x in value)


def as_signal(name: str, value: Any) -> Signal:
    """Accept a number, a signal, samples with their times or a function.

    * a number: a :class:`Constant`;
    * a :class:`Signal`: itself;
    * ``(t, values)``, two 1-D arrays of equal length: an :class:`Interpolated`
      signal, linear between the samples (see there why);
    * a function ``f(t) -> float``: a :class:`Function`.

    Anything else is a :class:`ParameterError` that summarises the value (an
    array by its shape and dtype, never printed whole).
    """
    if isinstance(value, Signal):
        return value
    if _is_samples(value):
        try:
            return Interpolated(*value)
        except ParameterError as exc:
            raise ParameterError(f"{name}: {exc}") from None
    if callable(value):
        return Function(value, name=name)
    if isinstance(value, np.ndarray) and value.ndim == 0:
        value = value.item()
    try:
        return Constant(v.real(name, value, allow_inf=True))
    except ParameterError:
        hint = (": an array needs its times, (t, values)" if isinstance(value, (np.ndarray, list, tuple))
                else "")
        raise ParameterError(
            f"{name} = {describe(value)}: expected a number, a Signal, samples (t, values) "
            f"or a function f(t) -> float{hint}") from None
