"""Task-space references for the arm's tool: hold a point, approach one, draw a circle.

A task law evaluates its reference at the measurement time ``t`` (s)::

    x_r = trajectory.position(t)       # (3,) m, base frame
    v_r = trajectory.velocity(t)       # (3,) m/s
    a_r = trajectory.acceleration(t)   # (3,) m/s^2 (feed-forward; zero where not given)
    q_r = trajectory.orientation(t)    # (w, x, y, z) unit quaternion, or None

Every trajectory here is smooth where a law feels it: the circle starts from
rest with its angular rate ramped in by a smoothstep (continuous velocity and
acceleration), and :class:`Approach` is the minimum-jerk segment (Flash and
Hogan 1985), so a reference never asks the arm for a step in velocity.

References
----------
T. Flash and N. Hogan, "The coordination of arm movements: an experimentally
confirmed mathematical model", J. Neurosci. 5(7), 1985 (the minimum-jerk
profile); Henriksson 2000, Figs 5.6-5.8 (the circle drawn on the tilted screen).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

from .._core import validate as v
from .._core.errors import ParameterError

__all__ = ["TaskTrajectory", "Hold", "Circle", "Approach", "Sequence"]


@runtime_checkable
class TaskTrajectory(Protocol):
    """What a task law reads of its reference (base frame, SI units)."""

    def position(self, t: float) -> np.ndarray:
        """The tool site's reference position (3,) (m) at time ``t`` (s)."""

    def velocity(self, t: float) -> np.ndarray:
        """Its time derivative (3,) (m/s)."""


def _vector3(name: str, value) -> np.ndarray:
    try:
        a = np.array(value, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise ParameterError(f"{name} = {value!r}: expected three finite numbers (m)") from None
    if a.shape != (3,) or not np.all(np.isfinite(a)):
        raise ParameterError(f"{name} = {np.asarray(value).tolist()!r}: expected three finite numbers")
    a.setflags(write=False)
    return a


def unit_vector(name: str, value, size: int, what: str, nonzero: str) -> np.ndarray:
    """``value`` as a read-only unit vector of ``size`` numbers; ParameterError naming
    ``what`` was expected (``nonzero``: the message for a zero or non-finite one)."""
    try:
        a = np.array(value, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise ParameterError(f"{name} = {value!r}: expected a {what}") from None
    norm = float(np.linalg.norm(a)) if a.shape == (size,) and np.all(np.isfinite(a)) else 0.0
    if norm < 1e-9:
        raise ParameterError(f"{name} = {np.asarray(value).tolist()!r}: expected a non-zero {nonzero}")
    a = a / norm
    a.setflags(write=False)
    return a


def _quaternion(name: str, value) -> np.ndarray | None:
    if value is None:
        return None
    return unit_vector(name, value, 4, "quaternion (w, x, y, z)", "quaternion (w, x, y, z)")


def acceleration_of(trajectory, t: float) -> np.ndarray:
    """``trajectory.acceleration(t)`` where it has one, else zeros (3,)."""
    acc = getattr(trajectory, "acceleration", None)
    return np.zeros(3) if acc is None else np.asarray(acc(t), dtype=float)


def orientation_of(trajectory, t: float) -> np.ndarray | None:
    """``trajectory.orientation(t)`` where it has one (a unit quaternion), else None."""
    ori = getattr(trajectory, "orientation", None)
    return None if ori is None else ori(t)


@dataclass(frozen=True, eq=False, init=False)
class Hold:
    """Stay at ``point_m`` (3,) (m, base frame), with ``orientation`` (w, x, y, z) or None
    (None: the law holds the orientation it starts with).  ``Hold(point_m, orientation=None)``."""

    point_m: np.ndarray
    orientation_wxyz: np.ndarray | None

    def __init__(self, point_m, orientation=None) -> None:
        object.__setattr__(self, "point_m", _vector3("Hold.point_m", point_m))
        object.__setattr__(self, "orientation_wxyz", _quaternion("Hold.orientation", orientation))

    def position(self, t: float) -> np.ndarray:
        return self.point_m.copy()

    def velocity(self, t: float) -> np.ndarray:
        return np.zeros(3)

    def acceleration(self, t: float) -> np.ndarray:
        return np.zeros(3)

    def orientation(self, t: float) -> np.ndarray | None:
        return None if self.orientation_wxyz is None else self.orientation_wxyz.copy()


def _smoothstep_integral(tau: float) -> tuple[float, float, float]:
    # s(tau) = 3 tau^2 - 2 tau^3 ramps the rate 0 -> 1 with zero slope at both ends:
    # returns (integral of s, s, ds/dtau) at tau in [0, 1]
    return tau ** 3 - 0.5 * tau ** 4, 3 * tau ** 2 - 2 * tau ** 3, 6 * tau - 6 * tau ** 2


@dataclass(frozen=True, eq=False)
class Circle:
    """A circle ``centre + r (cos phi u + sin phi v)`` traversed once per ``period_s``.

    Before ``start_s`` the reference rests at phase 0 (``centre + r u``); from
    ``start_s`` the angular rate rises from 0 to 2 pi / period over ``ramp_s``
    along a smoothstep (continuous velocity and acceleration), then stays.

    Parameters
    ----------
    centre_m : (3,) array
        The circle's centre (m, base frame).
    radius_m : float
        Its radius (m), > 0.
    axis_u, axis_v : (3,) arrays
        Two orthogonal directions spanning its plane (normalised here);
        phase increases from u towards v.
    period_s : float
        Time of one turn at full rate (s).
    start_s : float
        When the motion starts (s).
    ramp_s : float or None
        Duration of the rate ramp (s); None: a quarter of the period; 0: none
        (a step in velocity).
    """

    centre_m: np.ndarray
    radius_m: float
    axis_u: np.ndarray
    axis_v: np.ndarray
    period_s: float
    start_s: float = 0.0
    ramp_s: float | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "centre_m", _vector3("Circle.centre_m", self.centre_m))
        object.__setattr__(self, "radius_m", v.positive("Circle.radius_m", self.radius_m))
        u, w = _vector3("Circle.axis_u", self.axis_u), _vector3("Circle.axis_v", self.axis_v)
        nu, nw = float(np.linalg.norm(u)), float(np.linalg.norm(w))
        if nu < 1e-12 or nw < 1e-12:
            raise ParameterError(f"Circle axes {u.tolist()}, {w.tolist()}: expected non-zero vectors")
        u, w = u / nu, w / nw
        if abs(float(u @ w)) > 1e-6:
            raise ParameterError(f"Circle axes {u.tolist()}, {w.tolist()}: expected orthogonal "
                                 f"directions (cosine {float(u @ w):.3g})")
        for name, a in (("axis_u", u), ("axis_v", w)):
            a.setflags(write=False)
            object.__setattr__(self, name, a)
        object.__setattr__(self, "period_s", v.positive("Circle.period_s", self.period_s))
        object.__setattr__(self, "start_s", v.real("Circle.start_s", self.start_s))
        ramp = 0.25 * self.period_s if self.ramp_s is None else self.ramp_s
        object.__setattr__(self, "ramp_s", v.nonnegative("Circle.ramp_s", ramp))

    @property
    def rate(self) -> float:
        """The full angular rate 2 pi / period (rad/s)."""
        return 2.0 * math.pi / self.period_s

    def _phase(self, t: float) -> tuple[float, float, float]:
        # (phase, its rate, its acceleration)
        tl = t - self.start_s
        W, T = self.rate, self.ramp_s
        if tl <= 0.0:
            return 0.0, 0.0, 0.0
        if tl < T:
            i, s, ds = _smoothstep_integral(tl / T)
            return W * T * i, W * s, W * ds / T
        return W * (0.5 * T + (tl - T)), W, 0.0

    def phase(self, t: float) -> float:
        """The angle phi (rad) at time ``t`` (s): 0 before the start, growing without wrap."""
        return self._phase(t)[0]

    def position(self, t: float) -> np.ndarray:
        phi = self._phase(t)[0]
        return self.centre_m + self.radius_m * (math.cos(phi) * self.axis_u + math.sin(phi) * self.axis_v)

    def velocity(self, t: float) -> np.ndarray:
        phi, dphi, _ = self._phase(t)
        return self.radius_m * dphi * (-math.sin(phi) * self.axis_u + math.cos(phi) * self.axis_v)

    def acceleration(self, t: float) -> np.ndarray:
        phi, dphi, ddphi = self._phase(t)
        c, s = math.cos(phi), math.sin(phi)
        tangent, radial = -s * self.axis_u + c * self.axis_v, c * self.axis_u + s * self.axis_v
        return self.radius_m * (ddphi * tangent - dphi ** 2 * radial)


@dataclass(frozen=True, eq=False)
class Approach:
    """A minimum-jerk straight line from ``start_m`` to ``end_m`` over ``duration_s``,
    starting at ``start_s``: rest before, rest at ``end_m`` after (Flash and Hogan 1985)."""

    start_m: np.ndarray
    end_m: np.ndarray
    duration_s: float
    start_s: float = 0.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "start_m", _vector3("Approach.start_m", self.start_m))
        object.__setattr__(self, "end_m", _vector3("Approach.end_m", self.end_m))
        object.__setattr__(self, "duration_s", v.positive("Approach.duration_s", self.duration_s))
        object.__setattr__(self, "start_s", v.real("Approach.start_s", self.start_s))

    def _profile(self, t: float) -> tuple[float, float, float]:
        tau = min(max((t - self.start_s) / self.duration_s, 0.0), 1.0)
        T = self.duration_s
        if tau <= 0.0 or tau >= 1.0:
            return tau, 0.0, 0.0
        s = 10 * tau ** 3 - 15 * tau ** 4 + 6 * tau ** 5
        ds = (30 * tau ** 2 - 60 * tau ** 3 + 30 * tau ** 4) / T
        dds = (60 * tau - 180 * tau ** 2 + 120 * tau ** 3) / T ** 2
        return s, ds, dds

    def position(self, t: float) -> np.ndarray:
        return self.start_m + self._profile(t)[0] * (self.end_m - self.start_m)

    def velocity(self, t: float) -> np.ndarray:
        return self._profile(t)[1] * (self.end_m - self.start_m)

    def acceleration(self, t: float) -> np.ndarray:
        return self._profile(t)[2] * (self.end_m - self.start_m)


@dataclass(frozen=True, eq=False)
class Sequence:
    """Trajectories one after another: ``parts[i]`` from ``switch_s[i-1]`` to ``switch_s[i]``.

    Each part is evaluated at the absolute time ``t``; give parts that meet at
    the switch times (e.g. an :class:`Approach` ending where a :class:`Circle`
    starts, ``Circle.start_s`` at or after the switch).
    """

    parts: tuple
    switch_s: tuple[float, ...]

    def __post_init__(self) -> None:
        parts = tuple(self.parts)
        switches = tuple(v.real("Sequence.switch_s", s) for s in self.switch_s)
        if not parts or len(switches) != len(parts) - 1:
            raise ParameterError(f"Sequence: {len(parts)} part(s) and {len(switches)} switch "
                                 "time(s): expected one switch time fewer than parts")
        if any(b <= a for a, b in zip(switches, switches[1:])):
            raise ParameterError(f"Sequence.switch_s = {switches}: expected increasing times")
        for i, p in enumerate(parts):
            if not isinstance(p, TaskTrajectory):
                raise ParameterError(f"Sequence.parts[{i}] = {p!r}: expected a TaskTrajectory "
                                     "(position(t), velocity(t))")
        object.__setattr__(self, "parts", parts)
        object.__setattr__(self, "switch_s", switches)

    def part(self, t: float):
        """The part in effect at ``t``."""
        i = 0
        while i < len(self.switch_s) and t >= self.switch_s[i]:
            i += 1
        return self.parts[i]

    def position(self, t: float) -> np.ndarray:
        return np.asarray(self.part(t).position(t), dtype=float)

    def velocity(self, t: float) -> np.ndarray:
        return np.asarray(self.part(t).velocity(t), dtype=float)

    def acceleration(self, t: float) -> np.ndarray:
        return acceleration_of(self.part(t), t)

    def orientation(self, t: float) -> np.ndarray | None:
        return orientation_of(self.part(t), t)
