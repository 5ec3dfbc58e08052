"""Sensor models: what the controller sees instead of the true signals.

Both sensors are sampled at the controller period.  Noise is drawn from a seeded
``numpy.random.Generator`` before the run, so a run is reproducible and the
compiled and Python simulators see the same noise.

References
----------
Henriksson 2000, eqs. (7.1)-(7.2) (resolver nonlinearity) and Appendix C (force
sensor noise and low-pass filtering in the Simulink models).

The measurement functions are written once, as plain numeric functions
(:func:`quantise`, :func:`position_measure`, :func:`force_filter`): the
built-in sensors' steppers (and so the Python engine) call them, the compiled
engine calls their twins compiled from this source (:mod:`forcekit.models.kernels`).

Rounding rule: quantisation rounds half up, ``res * floor(x / res + 0.5)``.
It commutes with a shift by whole steps (``Q(x + res) = Q(x) + res``), as a
converter's fixed thresholds do, where round-half-to-even would send exact half
steps up or down by the parity of the count; it is also one expression in both
engines (NumPy's ``round`` has no compiled equivalent with the same ties).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

from .._core import validate as v
from .._core.jit import inline
from .._core.errors import ParameterError

__all__ = ["PositionSensor", "ForceSensor", "SensorModel", "SensorStepper", "quantise",
           "position_measure", "force_filter"]


@inline
def quantise(value, resolution):
    """``value`` rounded to a whole number of ``resolution`` steps, half up; unchanged at 0.

    Scalars or arrays (see the module's rounding rule).
    """
    if resolution > 0.0:
        return resolution * np.floor(value / resolution + 0.5)
    return value


@inline
def position_measure(q, noise, harmonics, resolution):
    """The position sensor at one sample: ``Q(q + sum_k a_k sin(k q + b_k) + n)`` (rad).

    ``harmonics`` is the (H, 3) array of (k, a_k, b_k) (:meth:`PositionSensor.harmonics_array`).
    """
    qm = q + noise
    for i in range(harmonics.shape[0]):
        qm += harmonics[i, 1] * math.sin(harmonics[i, 0] * q + harmonics[i, 2])
    return quantise(qm, resolution)


@inline
def force_filter(previous, force, noise, pole):
    """One step of the force sensor's low-pass: ``a F_f[k-1] + (1 - a)(F[k] + n[k])`` (N)."""
    return pole * previous + (1.0 - pole) * (force + noise)


class SensorStepper(Protocol):
    """A sensor during one run: true value at sample ``k`` in, measurement out."""

    def measure(self, value: float, k: int) -> float: ...


@runtime_checkable
class SensorModel(Protocol):
    """What the simulator needs of a sensor: a stepper per run.

    Any object with this method plugs into the Python engine; the built-in
    :class:`PositionSensor` and :class:`ForceSensor` also run compiled.
    """

    def start(self, Ts: float, n_samples: int) -> SensorStepper: ...


class _Stepper:
    __slots__ = ("measure",)

    def __init__(self, measure) -> None:
        self.measure = measure


@dataclass(frozen=True)
class PositionSensor:
    """Motor-angle measurement: resolver ripple, white noise, quantisation.

    ``q_meas = Q(q + sum_k a_k sin(k q + b_k) + n)``, with Q rounding to the
    ``resolution`` and n ~ N(0, noise_std^2).

    Parameters
    ----------
    noise_std : float
        Standard deviation of additive white noise (rad).
    resolution : float
        Quantisation step (rad); 0 for none.
    ripple : tuple of (int, float, float)
        Resolver harmonics (k, a_k [rad], b_k [rad]) of eq. (7.1); the thesis
        found k = 2 dominant, eq. (7.2).
    seed : int
        Seed of the noise generator.
    """

    noise_std: float = 0.0
    resolution: float = 0.0
    ripple: tuple[tuple[int, float, float], ...] = ()
    seed: int = 0

    def __post_init__(self) -> None:
        object.__setattr__(self, "noise_std", v.nonnegative("PositionSensor.noise_std", self.noise_std))
        object.__setattr__(self, "resolution", v.nonnegative("PositionSensor.resolution", self.resolution))
        harmonics = []
        for i, h in enumerate(self.ripple):
            if len(h) != 3 or int(h[0]) != h[0] or h[0] < 1:
                raise ParameterError(
                    f"PositionSensor.ripple[{i}] = {h!r}: expected (k, a_k, b_k) with whole k >= 1"
                )
            harmonics.append((int(h[0]), v.real(f"PositionSensor.ripple[{i}].a", h[1]),
                              v.real(f"PositionSensor.ripple[{i}].b", h[2])))
        object.__setattr__(self, "ripple", tuple(harmonics))

    @property
    def is_ideal(self) -> bool:
        return self.noise_std == 0 and self.resolution == 0 and not self.ripple

    def harmonics_array(self) -> np.ndarray:
        """The ripple as an (H, 3) float array, for the compiled simulator."""
        return np.array(self.ripple, dtype=float).reshape(-1, 3)

    def noise(self, n: int) -> np.ndarray:
        """The ``n`` noise samples of a run (rad)."""
        if self.noise_std == 0:
            return np.zeros(n)
        return self.noise_std * np.random.default_rng(self.seed).standard_normal(n)

    def start(self, Ts: float, n_samples: int) -> SensorStepper:
        """A stepper drawing this run's noise (``n_samples`` values)."""
        noise, harmonics, res = self.noise(n_samples), self.harmonics_array(), self.resolution
        return _Stepper(lambda q, k: float(position_measure(float(q), float(noise[k]), harmonics, res)))

    def measure(self, q, noise=0.0):
        """Apply the sensor to true motor angles (vectorised)."""
        q = np.asarray(q, float)
        qm = q + noise
        for k, a, b in self.ripple:
            qm = qm + a * np.sin(k * q + b)
        return quantise(qm, self.resolution)


@dataclass(frozen=True)
class ForceSensor:
    """Contact-force measurement: white noise, first-order low-pass, quantisation.

    The noisy sampled force passes ``a F_f[k-1] + (1 - a) F[k]`` with
    ``a = exp(-Ts / time_constant)``: the exact pole of ``1/(T s + 1)`` at the
    controller period, without an extra sample of delay.

    Parameters
    ----------
    noise_std : float
        Standard deviation of additive white noise (N).
    time_constant : float
        Low-pass time constant T (s); 0 for none (e.g. 0.4 for 1/(0.4 s + 1)).
    resolution : float
        Quantisation step (N); 0 for none.
    seed : int
        Seed of the noise generator.
    """

    noise_std: float = 0.0
    time_constant: float = 0.0
    resolution: float = 0.0
    seed: int = 1

    def __post_init__(self) -> None:
        for name in ("noise_std", "time_constant", "resolution"):
            object.__setattr__(self, name, v.nonnegative(f"ForceSensor.{name}", getattr(self, name)))

    def pole(self, Ts: float) -> float:
        """Discrete pole a of the low-pass at period Ts (0 when there is no filter)."""
        return 0.0 if self.time_constant == 0 else math.exp(-Ts / self.time_constant)

    def noise(self, n: int) -> np.ndarray:
        """The ``n`` noise samples of a run (N)."""
        if self.noise_std == 0:
            return np.zeros(n)
        return self.noise_std * np.random.default_rng(self.seed).standard_normal(n)

    def start(self, Ts: float, n_samples: int) -> SensorStepper:
        """A stepper with this run's noise and the filter at rest on the first value."""
        noise, a, res = self.noise(n_samples), self.pole(Ts), self.resolution
        filt = [math.nan]

        def measure(f: float, k: int) -> float:
            filt[0] = force_filter(f if k == 0 else filt[0], f, float(noise[k]), a)
            return float(quantise(filt[0], res))

        return _Stepper(measure)
