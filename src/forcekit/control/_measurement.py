"""The signals a law reads and writes: :class:`Measurement`, :class:`Wrench` and :class:`Command`.

A measurement is a value with named channels, sized for ``n`` joints (the
one-joint case is ``n = 1`` of the same value), and it is also a vector: the
layout of :class:`~forcekit.control.SignalLayout`, filled by its one builder
(``put_time``, ``put_joint``, ``put_true_state``, ``put_wrench``), which every
engine, the runtime loop and replay use.  For one joint the vector is::

    m[M_T]        time (s)
    m[M_Q]        measured motor position (motor rad)
    m[M_F]        measured contact force (N)
    m[M_R]        reference (rad for position laws, N for force laws)
    m[M_X:M_X+4]  true plant state [phi1, w1, phi2, w2]; NaN unless the run
                  allows controllers to read it (analysis comparisons)

A :class:`Command` is what a law returns: one torque per joint (Nm), named
``torque[j]``.  A one-joint law may return a plain float.

References
----------
python-control's named signals (``NamedSignal``, ``input_labels``); ROS'
``geometry_msgs/WrenchStamped`` (a force and a torque 3-vector with the frame
they are expressed in).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np

from .._core import validate as v
from .._core.errors import ParameterError
from ._signals import SignalLayout, put_joint, put_time, put_true_state, put_wrench

# the one-joint slots (SignalLayout(1)), read as constants by the compiled kernels
M_T, M_Q, M_F, M_R, M_X = 0, 1, 2, 3, 4
M_SIZE = 8

_ONE_JOINT = SignalLayout(1)
_ONE_JOINT_SIZE = _ONE_JOINT.size
_T, _Q, _F, _R = (_ONE_JOINT.time, _ONE_JOINT.position.start, _ONE_JOINT.force.start,
                  _ONE_JOINT.reference.start)
_X = _ONE_JOINT.true_state

__all__ = ["Measurement", "Command", "Wrench", "WrenchFrame", "M_T", "M_Q", "M_F", "M_R", "M_X",
           "M_SIZE"]

WrenchFrame = Literal["sensor", "tool", "base"]
_FRAMES = ("sensor", "tool", "base")
_WRENCH_NAMES = ("Fx", "Fy", "Fz", "Tx", "Ty", "Tz")


def _readonly(a: np.ndarray) -> np.ndarray:
    a.setflags(write=False)
    return a


def _joint_values(name: str, value, n: int | None, *, broadcast: bool) -> np.ndarray:
    """A finite float vector of ``n`` joint values (a scalar broadcasts where allowed)."""
    try:
        arr = np.asarray(value)
    except ValueError:                      # ragged nesting
        raise ParameterError(f"{name} = {value!r}: expected a number or a 1-D sequence") from None
    if arr.ndim == 0:
        x = v.real(name, value)
        if n is None or broadcast or n == 1:
            return np.full(1 if n is None else n, x)
        raise ParameterError(f"{name} = {value!r}: expected {n} values, one per joint")
    if arr.ndim != 1 or arr.size == 0 or (n is not None and arr.size != n):
        expected = f"{n} values, one per joint" if n is not None else "a number or a 1-D sequence"
        raise ParameterError(f"{name} = {np.asarray(value).tolist()!r}: {arr.size} values of "
                             f"shape {arr.shape}; expected {expected}")
    return np.array([v.real(f"{name}[{j}]", x) for j, x in enumerate(arr.tolist())])


def _vector3(name: str, value) -> tuple[float, float, float]:
    arr = np.asarray(value)
    if arr.shape != (3,):
        raise ParameterError(f"{name} = {arr.tolist()!r}: expected a 3-vector (x, y, z)")
    return tuple(v.real(f"{name}[{i}]", x) for i, x in enumerate(arr.tolist()))


@dataclass(frozen=True)
class Wrench:
    """A six-axis force/torque measurement in a named frame.

    Parameters
    ----------
    force : (float, float, float)
        Force (N) along x, y, z of ``frame``.
    torque : (float, float, float)
        Torque (Nm) about x, y, z of ``frame``.
    frame : {'sensor', 'tool', 'base'}
        The frame both vectors are expressed in.
    """

    force: tuple[float, float, float] = (0.0, 0.0, 0.0)
    torque: tuple[float, float, float] = (0.0, 0.0, 0.0)
    frame: WrenchFrame = "sensor"

    def __post_init__(self) -> None:
        object.__setattr__(self, "force", _vector3("Wrench.force", self.force))
        object.__setattr__(self, "torque", _vector3("Wrench.torque", self.torque))
        if self.frame not in _FRAMES:
            raise ParameterError(f"Wrench.frame = {self.frame!r}: expected 'sensor', 'tool' or 'base'")

    @property
    def labels(self) -> tuple[str, ...]:
        """The six components' names, ``Fx`` ... ``Tz``."""
        return _WRENCH_NAMES

    def to_array(self) -> np.ndarray:
        """``[Fx, Fy, Fz, Tx, Ty, Tz]`` (N, Nm)."""
        return np.array(self.force + self.torque)

    @classmethod
    def from_array(cls, w, frame: WrenchFrame = "sensor") -> Wrench:
        """The wrench of a 6-vector ``[Fx, Fy, Fz, Tx, Ty, Tz]``."""
        w = np.asarray(w, dtype=float)
        if w.shape != (6,):
            raise ParameterError(f"wrench = {w.tolist()!r}: expected six values [Fx, Fy, Fz, Tx, Ty, Tz]")
        return cls(tuple(w[:3].tolist()), tuple(w[3:].tolist()), frame)


class Measurement:
    """One sample of what a law is given: time, and per joint position, force, reference.

    Parameters
    ----------
    t : float
        Time (s).
    position : float or sequence of n floats
        Measured motor positions (motor rad); their number sets ``n_joints``.
    force : float or sequence of n floats
        Measured contact force along each joint's line (N); a number is every
        joint's.
    reference : float or sequence of n floats
        Each joint's reference: position (rad) or force (N), depending on the
        law (a task-space law gives it its own meaning); a number is every joint's.
    true_state : 4 floats, or (n, 4) floats, optional
        The plant's true state ``[phi1, w1, phi2, w2]`` per joint, for
        analysis comparisons only.
    wrench : Wrench, optional
        A six-axis force/torque measurement.

    Notes
    -----
    With one joint (``position`` a number) the channels read back as numbers
    and ``true_state`` as a 4-tuple, as they always have; with ``n > 1`` as
    read-only arrays.  :meth:`to_array` writes the vector of :attr:`layout`
    through the one builder, :meth:`from_array` reads one back.
    """

    __slots__ = ("t", "position", "force", "reference", "true_state", "wrench", "_n")

    def __init__(self, t: float, position, force=0.0, reference=0.0, true_state=None,
                 wrench: Wrench | None = None) -> None:
        scalar = np.ndim(position) == 0
        q = _joint_values("Measurement.position", position, None, broadcast=False)
        n = q.size
        f = _joint_values("Measurement.force", force, n, broadcast=True)
        r = _joint_values("Measurement.reference", reference, n, broadcast=True)
        x = None
        if true_state is not None:
            xs = np.asarray(true_state, dtype=float)
            if xs.size != 4 * n or (xs.ndim == 2 and xs.shape != (n, 4)) or xs.ndim > 2:
                shape = "4 values" if n == 1 else f"({n}, 4) values, per joint"
                raise ParameterError(f"Measurement.true_state = {xs.tolist()!r}: expected {shape} "
                                     "[phi1, w1, phi2, w2]")
            x = xs.reshape(n, 4)
        if wrench is not None and not isinstance(wrench, Wrench):
            raise ParameterError(f"Measurement.wrench = {wrench!r}: expected a Wrench or None")
        put = object.__setattr__
        put(self, "t", v.real("Measurement.t", t))
        put(self, "_n", n)
        if scalar:
            put(self, "position", float(q[0]))
            put(self, "force", float(f[0]))
            put(self, "reference", float(r[0]))
            put(self, "true_state", None if x is None else tuple(float(s) for s in x[0]))
        else:
            put(self, "position", _readonly(q))
            put(self, "force", _readonly(f))
            put(self, "reference", _readonly(r))
            put(self, "true_state", None if x is None else _readonly(x.copy()))
        put(self, "wrench", wrench)

    def __setattr__(self, name, value):
        raise AttributeError(f"Measurement is frozen: cannot set {name!r}")

    def __delattr__(self, name):
        raise AttributeError(f"Measurement is frozen: cannot delete {name!r}")

    # --- what it is -----------------------------------------------------------
    @property
    def n_joints(self) -> int:
        """Number of joints."""
        return self._n

    @property
    def layout(self) -> SignalLayout:
        """The vector layout this measurement fills (joints, wrench and its frame)."""
        w = self.wrench
        return SignalLayout(self._n, w is not None, "sensor" if w is None else w.frame)

    @property
    def labels(self) -> tuple[str, ...]:
        """The channels' names, in vector order (``time``, ``position[0]``, ...)."""
        return self.layout.labels

    def __getitem__(self, label: str) -> float:
        """One channel by name, e.g. ``m["force[1]"]`` or ``m["wrench.Fz"]``."""
        return float(self.to_array()[self.layout.index(label)])

    def _key(self):
        vec = lambda a: tuple(np.atleast_1d(a).ravel().tolist())  # noqa: E731
        return (self.t, vec(self.position), vec(self.force), vec(self.reference),
                None if self.true_state is None else vec(self.true_state), self.wrench,
                np.ndim(self.position) == 0)

    def __eq__(self, other) -> bool:
        if not isinstance(other, Measurement):
            return NotImplemented
        return self._key() == other._key()

    def __hash__(self) -> int:
        return hash(self._key())

    def __repr__(self) -> str:
        fmt = lambda a: repr(a) if np.ndim(a) == 0 else repr(np.asarray(a).tolist())  # noqa: E731
        extra = "" if self.true_state is None else f", true_state={fmt(self.true_state)}"
        extra += "" if self.wrench is None else f", wrench={self.wrench!r}"
        return (f"Measurement(t={self.t!r}, position={fmt(self.position)}, force={fmt(self.force)}, "
                f"reference={fmt(self.reference)}{extra})")

    # --- as a vector ------------------------------------------------------------
    def to_array(self, out: np.ndarray | None = None) -> np.ndarray:
        """Write the measurement vector of :attr:`layout` into ``out`` (allocated if None)."""
        if self.wrench is None and type(self.position) is float:
            # one joint given as numbers (every sample of a one-joint loop): the builder alone
            if out is None:
                out = np.empty(_ONE_JOINT_SIZE)
            elif len(out) != _ONE_JOINT_SIZE:
                _ONE_JOINT.check(out)
            # the builder's slots for n = 1, written here without its calls (a session's
            # step of a Measurement pays every nanosecond of this)
            out[_T], out[_Q], out[_F], out[_R] = self.t, self.position, self.force, self.reference
            x = self.true_state
            if x is None:
                out[_X] = math.nan
            else:
                out[_X] = x
            return out
        layout = self.layout
        if out is None:
            out = np.empty(layout.size)
        else:
            layout.check(out)
        n = self._n
        q, f, r = (np.atleast_1d(a) for a in (self.position, self.force, self.reference))
        put_time(out, self.t)
        x = self.true_state
        states = np.full((n, 4), math.nan) if x is None else np.reshape(np.asarray(x, float), (n, 4))
        for j in range(n):
            put_joint(out, n, j, q[j], f[j], r[j])
            put_true_state(out, n, j, states[j], x is not None)
        if self.wrench is not None:
            put_wrench(out, n, self.wrench.to_array())
        return out

    @classmethod
    def from_array(cls, m, layout: SignalLayout | None = None) -> Measurement:
        """The measurement a vector holds, read by ``layout`` (default: one joint, no wrench).

        The true state is None when it is all NaN (the run did not let the law read it).
        """
        layout = SignalLayout() if layout is None else layout
        if not isinstance(layout, SignalLayout):
            raise ParameterError(f"layout = {layout!r}: expected a SignalLayout")
        m = np.asarray(m, dtype=float)
        if m.ndim != 1:
            raise ParameterError(f"measurement vector of shape {m.shape}: expected a 1-D vector")
        layout.check(m)
        n = layout.n_joints
        x = m[layout.true_state].reshape(n, 4)
        true_state = None if np.all(np.isnan(x)) else (x[0] if n == 1 else x)
        wrench = (Wrench.from_array(m[layout.wrench_slice], layout.wrench_frame)
                  if layout.wrench else None)
        one = (lambda a: float(a[0])) if n == 1 else (lambda a: a)  # noqa: E731
        return cls(float(m[layout.time]), one(m[layout.position]), one(m[layout.force]),
                   one(m[layout.reference]), true_state, wrench)


@dataclass(frozen=True, eq=False)
class Command:
    """What a law returns each sample: a torque per joint (Nm).

    Parameters
    ----------
    torque : float or sequence of n floats
        Motor torques (Nm), named ``torque[j]``; a number is one joint's.
    """

    torque: float | np.ndarray

    def __post_init__(self) -> None:
        if np.ndim(self.torque) == 0:
            object.__setattr__(self, "torque", v.real("Command.torque", self.torque))
        else:
            object.__setattr__(self, "torque", _readonly(
                _joint_values("Command.torque", self.torque, None, broadcast=False)))

    @property
    def n_joints(self) -> int:
        """Number of joints."""
        return int(np.size(self.torque))

    @property
    def labels(self) -> tuple[str, ...]:
        """The channels' names, ``torque[0]`` ... ``torque[n-1]``."""
        return tuple(f"torque[{j}]" for j in range(self.n_joints))

    def __getitem__(self, label: str) -> float:
        try:
            j = self.labels.index(label)
        except ValueError:
            raise ParameterError(f"channel {label!r}: expected one of {', '.join(self.labels)}") from None
        return float(self.to_array()[j])

    def __eq__(self, other) -> bool:
        if not isinstance(other, Command):
            return NotImplemented
        return np.ndim(self.torque) == np.ndim(other.torque) and np.array_equal(self.torque, other.torque)

    def __hash__(self) -> int:
        return hash(tuple(np.atleast_1d(self.torque).tolist()))

    def to_array(self, out: np.ndarray | None = None) -> np.ndarray:
        """The torques as a vector of ``n_joints`` (into ``out`` if given)."""
        u = np.atleast_1d(self.torque)
        if out is None:
            return u.astype(float, copy=True)
        if len(out) != u.size:
            raise ParameterError(f"command vector of length {len(out)}: expected {u.size}")
        out[:] = u
        return out

    @classmethod
    def from_array(cls, u) -> Command:
        """The command of a torque vector (Nm)."""
        return cls(np.asarray(u, dtype=float))

    @staticmethod
    def torques(u, n_joints: int) -> np.ndarray:
        """What a law returned (a float, a sequence, a :class:`Command`) as ``n_joints`` torques.

        Non-finite torques are kept (the supervisor refuses them with a fault);
        a count that does not match is a ParameterError.
        """
        if isinstance(u, Command):
            u = u.torque
        arr = np.asarray(u, dtype=float)
        if arr.ndim > 1 or arr.size != n_joints:
            raise ParameterError(f"the law returned {arr.size} torque(s) of shape {arr.shape}: "
                                 f"expected {n_joints}, one per joint (Nm)")
        return arr.reshape(n_joints)

