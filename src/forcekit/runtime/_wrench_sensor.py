"""A six-axis force/torque sensor's imperfections: a wrapper of any backend with a wrench.

``WrenchSensorEffects(backend, noise_N=0.05, noise_Nm=0.005, cutoff_hz=200.0,
bias=(...))`` is itself a :class:`RobotBackend`: every ``read`` passes the
wrapped backend's measurement on with its wrench changed as a real strain-gauge
sensor changes it, per sample at the loop's period ``Ts``::

    y[k] = y[k-1] + a (w[k] - y[k-1]),  a = 1 - exp(-2 pi cutoff_hz Ts)   (the sensor's filter)
    reading[k] = y[k] + bias + n[k],    n[k] ~ N(0, diag(noise_N^2 I3, noise_Nm^2 I3))

(the filter starts at the first sample; the white noise comes after it: the
electronics and the digitisation).  Positions, forces and every other channel
pass unchanged; so do ``start``, ``write``, ``stop`` and the wrapped backend's
attributes (``contact_wrench``, ``sensor_wrench``, ...).  The noise comes from
a ``numpy.random.Generator`` seeded with ``seed`` at every ``start``: the same
run reads the same noise.

References
----------
ATI Industrial Automation, *F/T Transducer Manual* (resolution, the low-pass
filter of the sensor's electronics, bias); L. Villani, J. De Schutter, "Force
control", *Springer Handbook of Robotics*, 2008, ch. 7 (force sensor noise and
filtering).
"""

from __future__ import annotations

import math

import numpy as np

from .._core import validate as v
from .._core.errors import ParameterError
from ._backend import RobotBackend

__all__ = ["WrenchSensorEffects"]


class WrenchSensorEffects(RobotBackend):
    """``backend`` read through a force/torque sensor with noise, a low-pass and a bias.

    Parameters
    ----------
    backend : RobotBackend
        Any backend whose ``layout`` has a wrench (``SignalLayout(n, wrench=True)``).
    noise_N, noise_Nm : float
        Standard deviations of the white noise on each force (N) and torque (N m)
        component, >= 0.
    cutoff_hz : float, optional
        The sensor's first-order low-pass (Hz), below the Nyquist frequency of
        the loop's period; None: no filter.
    bias : array_like (6,)
        A constant offset added to the reading (N, N m).
    seed : int
        Seed of the noise (>= 0).

    Attributes
    ----------
    readings : ndarray (k, 6)
        The altered wrenches read since ``start`` (a copy).
    """

    def __init__(self, backend: RobotBackend, *, noise_N: float = 0.0, noise_Nm: float = 0.0,
                 cutoff_hz: float | None = None, bias=(0.0,) * 6, seed: int = 0) -> None:
        if not isinstance(backend, RobotBackend):
            raise ParameterError(f"backend = {backend!r}: expected a RobotBackend whose layout has "
                                 "a wrench (e.g. forcekit.multibody.MujocoArm)")
        layout = backend.layout
        if layout.wrench_slice is None:
            raise ParameterError(f"backend {type(backend).__name__}: its layout {layout!r} has no "
                                 "wrench; expected a backend that reads a six-axis wrench "
                                 "(SignalLayout(n, wrench=True))")
        self.noise_N = v.nonnegative("WrenchSensorEffects.noise_N", noise_N)
        self.noise_Nm = v.nonnegative("WrenchSensorEffects.noise_Nm", noise_Nm)
        self.cutoff_hz = None if cutoff_hz is None else v.positive("WrenchSensorEffects.cutoff_hz",
                                                                   cutoff_hz)
        try:
            b = np.array(bias, dtype=float)
        except (TypeError, ValueError):
            b = np.full(1, np.nan)
        if b.shape != (6,) or not np.all(np.isfinite(b)):
            raise ParameterError(f"WrenchSensorEffects.bias = {bias!r}: expected 6 finite numbers "
                                 "[Fx, Fy, Fz, Tx, Ty, Tz] (N, N m)")
        if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
            raise ParameterError(f"WrenchSensorEffects.seed = {seed!r}: expected an integer >= 0")
        self.bias, self.seed = b, int(seed)
        self.backend = backend
        self.n_joints = backend.n_joints
        self.provides_true_state = backend.provides_true_state
        self.command_mode = backend.command_mode
        self._layout = layout
        self._slice = layout.wrench_slice
        self._sd = np.r_[np.full(3, self.noise_N), np.full(3, self.noise_Nm)]
        self._gain = 1.0
        self._rng = np.random.default_rng(self.seed)
        self._filtered: np.ndarray | None = None
        self._readings: list[np.ndarray] = []

    @property
    def layout(self):
        return self._layout

    def __getattr__(self, name):       # contact_wrench, sensor_wrench, states ... of the wrapped backend
        if name.startswith("_") or name == "backend":
            raise AttributeError(name)
        return getattr(self.backend, name)

    def start(self, Ts: float, n_cycles: int) -> None:
        if self.cutoff_hz is not None:
            if self.cutoff_hz >= 0.5 / Ts:
                raise ParameterError(f"WrenchSensorEffects.cutoff_hz = {self.cutoff_hz!r}: expected "
                                     f"a cut-off below the Nyquist frequency {0.5 / Ts:g} Hz of "
                                     f"Ts = {Ts:g} s")
            self._gain = -math.expm1(-2.0 * math.pi * self.cutoff_hz * Ts)
        self.backend.start(Ts, n_cycles)
        self._rng = np.random.default_rng(self.seed)
        self._filtered = None
        self._readings = []

    def warm_up(self) -> None:
        self.backend.warm_up()

    def read(self, m: np.ndarray) -> bool:
        fresh = self.backend.read(m)
        w = np.array(m[self._slice], dtype=float)
        if self._filtered is None:
            self._filtered = w
        else:
            self._filtered = self._filtered + self._gain * (w - self._filtered)
        reading = self._filtered + self.bias
        if self.noise_N or self.noise_Nm:
            reading = reading + self._sd * self._rng.standard_normal(6)
        m[self._slice] = reading
        self._readings.append(reading)
        return fresh

    def write(self, torque) -> None:
        self.backend.write(torque)

    def stop(self) -> None:
        self.backend.stop()

    @property
    def readings(self) -> np.ndarray:
        return np.array(self._readings).reshape(-1, 6)
