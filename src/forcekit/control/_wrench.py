"""Six-axis wrench sensing: bias or tare, tool gravity, low-pass, sensor -> tool -> base.

A wrist force/torque sensor reads the wrench between the arm and the tool in
its own frame, about its own origin.  A force law wants the wrench the TOOL
EXERTS ON THE ENVIRONMENT, in the base frame, about the tool site (the pen
tip).  :class:`WrenchProcessing` turns one into the other, one sample at a
time, with its state (the tare and the filter) in a float array the caller
owns, as every block of :mod:`forcekit.control` does::

    proc = WrenchProcessing(tool_mass_kg=0.3, tool_cog_m=(0, 0, 0.05),
                            tool_offset_m=(0, 0, 0.12), lowpass_hz=50.0)
    state = proc.initial_state()
    f_exerted = proc.process(state, raw_wrench_sensor, R_base_sensor)

The sensor's convention is MuJoCo's ``force``/``torque`` sensors: the wrench
the arm side (the parent body) exerts on the tool side (the child body that
holds the sensor site), expressed in the site frame, the moment about the
site.  For a tool of mass ``m`` with its centre of gravity at ``c`` (sensor
frame) the quasi-static balance of the tool (gravity ``g_s = R^T g``, the
environment's reaction ``-w_exerted``) reads::

    raw = bias - w_gravity + w_exerted,   w_gravity = [m g_s, c x (m g_s)]

so the compensated ``raw - bias + w_gravity`` is the exerted wrench itself
(about the sensor origin, in the sensor frame): with this convention the sign
from "sensor reading" to "exerted on the environment" is +1, and it is checked
against the contact wrench of a MuJoCo arm pressing a board in the tests.  The
tool's own inertial forces while it accelerates are not removed (a static
model).

Wrench vectors are ``[Fx, Fy, Fz, Tx, Ty, Tz]`` (N, N m).

References
----------
R. Featherstone, *Rigid Body Dynamics Algorithms*, Springer 2008, sec. 2.8
(coordinate transforms of force vectors: ``n_B = n_A - r x f``).
B. Siciliano, L. Villani, *Robot Force Control*, Kluwer 1999, sec. 1.3
(wrist force sensors, the wrench referred to the end effector).
D. Kubus, T. Kroger, F. M. Wahl, "On-line estimation of inertial parameters
using a recursive total least-squares approach", IEEE/RSJ IROS 2008 (the
static gravity model of a sensor's load; see
:class:`~forcekit.identification.ToolLoadEstimator`).
MuJoCo documentation, sensor/force and sensor/torque (the site frame; the
interaction force between the site's body and its parent).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from .._core import validate as v
from .._core.errors import ParameterError

__all__ = ["WrenchProcessing", "rotate_wrench", "shift_wrench", "tool_gravity_wrench", "GRAVITY"]

#: Gravity in the base frame (m/s^2): z up.
GRAVITY = (0.0, 0.0, -9.81)
_COMPONENTS = ("Fx", "Fy", "Fz", "Tx", "Ty", "Tz")
#: Sensor reading -> wrench exerted on the environment, for MuJoCo's force/torque sensors
#: (the arm side's wrench on the tool side): the module docstring's balance.
_EXERTED_SIGN = 1.0
# state slots: [0] started, [1:7] offset (bias or tare), [7:13] the filter's output
_STATE_SIZE = 13


def _vector(name: str, value, n: int) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ParameterError(f"{name} = {value!r}: expected {n} real numbers") from None
    if arr.shape != (n,):
        raise ParameterError(f"{name} = {value!r}: expected {n} real numbers, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ParameterError(f"{name} = {arr.tolist()!r}: expected finite numbers")
    return arr


def _skew(a) -> np.ndarray:
    """``[a]x``: ``[a]x b = a x b``."""
    x, y, z = (float(c) for c in a)
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])


def _rotation(name: str, R) -> np.ndarray:
    try:
        arr = np.asarray(R, dtype=float)
    except (TypeError, ValueError):
        raise ParameterError(f"{name} = {R!r}: expected a 3 x 3 rotation matrix") from None
    if arr.shape != (3, 3):
        raise ParameterError(f"{name}: an array of shape {arr.shape}; expected a 3 x 3 rotation "
                             "matrix")
    return arr


def rotate_wrench(w, R) -> np.ndarray:
    """The wrench ``w`` expressed in another frame: ``[R f, R tau]``.

    Parameters
    ----------
    w : array_like (6,)
        ``[Fx, Fy, Fz, Tx, Ty, Tz]`` (N, N m) in frame A.
    R : array_like (3, 3)
        The rotation B <- A (the columns are A's axes in B).

    Returns
    -------
    ndarray (6,)
        The same wrench in frame B (the moment's reference point is unchanged).
    """
    w = np.asarray(w, dtype=float)
    R = _rotation("rotate_wrench: R", R)
    return np.concatenate((R @ w[:3], R @ w[3:6]))


def shift_wrench(w, r) -> np.ndarray:
    """The wrench ``w`` with its moment taken about another point: ``[f, tau - r x f]``.

    Parameters
    ----------
    w : array_like (6,)
        ``[f, tau]`` (N, N m), the moment about a point A.
    r : array_like (3,)
        The vector from A to the new reference point B (m), in the frame of ``w``.

    Returns
    -------
    ndarray (6,)
        ``[f, tau_B]`` with ``tau_B = tau_A - r x f`` (Featherstone 2008, sec. 2.8).
    """
    w = np.asarray(w, dtype=float)
    r = np.asarray(r, dtype=float)
    return np.concatenate((w[:3], w[3:6] - np.cross(r, w[:3])))


def tool_gravity_wrench(mass_kg: float, cog_m, R_base_sensor, gravity=GRAVITY) -> np.ndarray:
    """The wrench gravity exerts on the tool, in the sensor frame, about the sensor origin.

    ``[m g_s, c x (m g_s)]`` with ``g_s = R^T g``: what a sensor of MuJoCo's
    convention reads, with the opposite sign, while the tool rests in free space.

    Parameters
    ----------
    mass_kg : float
        The tool's mass (kg).
    cog_m : array_like (3,)
        Its centre of gravity in the sensor frame (m).
    R_base_sensor : array_like (3, 3)
        The sensor's orientation, base <- sensor.
    gravity : array_like (3,)
        Gravity in the base frame (m/s^2).

    Returns
    -------
    ndarray (6,)
    """
    R = _rotation("tool_gravity_wrench: R_base_sensor", R_base_sensor)
    f = float(mass_kg) * (R.T @ np.asarray(gravity, dtype=float))
    return np.concatenate((f, np.cross(np.asarray(cog_m, dtype=float), f)))


@dataclass(frozen=True)
class WrenchProcessing:
    """Raw sensor wrench -> the wrench the tool exerts on the environment (base frame, tool site).

    Each :meth:`process` call, in this order: subtract the bias (or the tare,
    taken at the first call), add back the tool's gravity wrench at the
    sensor's current orientation (its mass and centre of gravity), low-pass
    (first order), take the sign of "exerted by the tool" (+1 for MuJoCo's
    sensors, see the module docstring), move the moment to the tool site and
    rotate to the base frame.

    Parameters
    ----------
    tool_mass_kg : float
        The mass the sensor carries beyond its own origin (kg, >= 0).
    tool_cog_m : array_like (3,)
        Its centre of gravity in the sensor frame (m).
    bias : array_like (6,)
        The sensor's offset ``[Fx, Fy, Fz, Tx, Ty, Tz]`` (N, N m), subtracted
        from every reading.  Zero when ``tare`` is set (the tare replaces it).
    tool_offset_m : array_like (3,)
        From the sensor origin to the tool site, in the sensor frame (m).
    lowpass_hz : float, optional
        Cut-off of a first-order low-pass (Hz), discretised exactly for a
        zero-order-hold input at ``Ts``; below the Nyquist frequency ``0.5/Ts``.
        None: no filter.
    tare : bool
        Take the bias at the first call: the reading then minus the tool's
        gravity wrench at that pose (the tool must touch nothing then).
    Ts : float
        The period between calls (s); the low-pass needs it.

    Notes
    -----
    The tool's inertial forces while it accelerates are not compensated.

    References
    ----------
    Siciliano & Villani 1999, sec. 1.3; Featherstone 2008, sec. 2.8; Kubus,
    Kroger & Wahl 2008 (the gravity model).
    """

    tool_mass_kg: float = 0.0
    tool_cog_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    bias: tuple[float, ...] = (0.0,) * 6
    tool_offset_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    lowpass_hz: float | None = None
    tare: bool = False
    Ts: float = 0.002

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        set_(self, "tool_mass_kg", v.nonnegative("WrenchProcessing.tool_mass_kg", self.tool_mass_kg))
        for name, n in (("tool_cog_m", 3), ("bias", 6), ("tool_offset_m", 3)):
            arr = _vector(f"WrenchProcessing.{name}", getattr(self, name), n)
            set_(self, name, tuple(float(x) for x in arr))
        set_(self, "Ts", v.positive("WrenchProcessing.Ts", self.Ts))
        if not isinstance(self.tare, bool):
            raise ParameterError(f"WrenchProcessing.tare = {self.tare!r}: expected True or False")
        if self.tare and any(self.bias):
            raise ParameterError(f"WrenchProcessing.bias = {self.bias!r} with tare=True: expected "
                                 "zeros (the tare taken at the first call replaces the bias)")
        if self.lowpass_hz is not None:
            fc = v.positive("WrenchProcessing.lowpass_hz", self.lowpass_hz)
            if fc >= 0.5 / self.Ts:
                raise ParameterError(f"WrenchProcessing.lowpass_hz = {fc!r}: expected a cut-off "
                                     f"below the Nyquist frequency {0.5 / self.Ts:g} Hz of "
                                     f"Ts = {self.Ts:g} s")
            set_(self, "lowpass_hz", fc)

    # --- state -----------------------------------------------------------------------
    @property
    def state_size(self) -> int:
        """Length of the state array: a started flag, the offset (6), the filter (6)."""
        return _STATE_SIZE

    @property
    def state_names(self) -> tuple[str, ...]:
        """One name per state slot (``wrench.offset.Fx``, ``wrench.filtered.Fx``, ...)."""
        return (("wrench.started",) + tuple(f"wrench.offset.{c}" for c in _COMPONENTS)
                + tuple(f"wrench.filtered.{c}" for c in _COMPONENTS))

    def initial_state(self) -> np.ndarray:
        """A fresh state: not started (the tare and the filter start at the first call)."""
        state = np.zeros(_STATE_SIZE)
        state[1:7] = self.bias
        return state

    @functools.cached_property
    def smoothing(self) -> float:
        """The low-pass's gain per call, ``1 - exp(-2 pi fc Ts)`` (1: no filter)."""
        if self.lowpass_hz is None:
            return 1.0
        return -math.expm1(-2.0 * math.pi * self.lowpass_hz * self.Ts)

    # --- the map ---------------------------------------------------------------------
    def _matrices(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(G (6, 3), S (3, 3), g): gravity wrench = G R^T g, shifted moment = tau - S f."""
        cached = self.__dict__.get("_cached")
        if cached is None:
            G = self.tool_mass_kg * np.vstack((np.eye(3), _skew(self.tool_cog_m)))
            cached = (G, _skew(self.tool_offset_m), np.asarray(GRAVITY, dtype=float))
            object.__setattr__(self, "_cached", cached)
        return cached

    def gravity_wrench(self, R_base_sensor) -> np.ndarray:
        """The tool's gravity wrench at this orientation (sensor frame, about the sensor origin)."""
        G, _, g = self._matrices()
        return G @ (_rotation("WrenchProcessing: R_base_sensor", R_base_sensor).T @ g)

    def compensate(self, state: np.ndarray, raw_wrench_sensor, R_base_sensor) -> np.ndarray:
        """Bias (or tare) and tool gravity removed, low-passed: sensor frame, sensor origin.

        Updates ``state`` in place; :meth:`process` is this, moved to the tool
        site and rotated to the base frame.
        """
        return self._compensate(state, raw_wrench_sensor,
                                _rotation("WrenchProcessing: R_base_sensor", R_base_sensor))

    def _compensate(self, state: np.ndarray, raw_wrench_sensor, R: np.ndarray) -> np.ndarray:
        raw = np.asarray(raw_wrench_sensor, dtype=float)
        if raw.shape != (6,):
            raise ParameterError(f"WrenchProcessing: raw_wrench_sensor = {raw_wrench_sensor!r}: "
                                 f"expected 6 real numbers, got shape {raw.shape}")
        G, _, g = self._matrices()
        w = raw + G @ (g @ R)                         # + the gravity wrench, G R^T g
        if state[0] == 0.0:                           # the first call
            if self.tare:           # the reading at rest carries -gravity: what is left is offset
                state[1:7] = w
            state[7:13] = w - state[1:7]
            state[0] = 1.0
        w -= state[1:7]
        if self.lowpass_hz is not None:
            filtered = state[7:13]
            filtered += self.smoothing * (w - filtered)
            w = filtered.copy()
        return w if _EXERTED_SIGN == 1.0 else _EXERTED_SIGN * w

    def process(self, state: np.ndarray, raw_wrench_sensor, R_base_sensor) -> np.ndarray:
        """The wrench the tool exerts on the environment: base frame, about the tool site.

        Parameters
        ----------
        state : ndarray (state_size,)
            From :meth:`initial_state`; updated in place.
        raw_wrench_sensor : array_like (6,)
            The sensor's reading ``[Fx, Fy, Fz, Tx, Ty, Tz]`` (N, N m), sensor frame.
        R_base_sensor : array_like (3, 3)
            The sensor's orientation, base <- sensor.

        Returns
        -------
        ndarray (6,)
            ``[f, tau]`` (N, N m) in the base frame, the moment about the tool site.
        """
        R = _rotation("WrenchProcessing: R_base_sensor", R_base_sensor)
        w = self._compensate(state, raw_wrench_sensor, R)
        _, S, _ = self._matrices()
        out = np.empty(6)
        out[:3] = R @ w[:3]
        out[3:] = R @ (w[3:] - S @ w[:3])           # shift_wrench to the tool site, then rotate
        return out
