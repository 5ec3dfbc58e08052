"""Sensor faults injected on the robot side: a wrapper of any robot backend.

``SensorFaults(backend, faults)`` is itself a :class:`RobotBackend`: the loop
(in process) or a robot process reads through it, and each
:class:`InjectedFault` corrupts the measurement while it is active, as a failing
sensor would.  The kinds, and what the supervisor sees::

    dropout   read() returns False: no fresh measurement        stale watchdog ("stale measurement")
    nan       the position (or the force) reads NaN             stale watchdog (non-finite readings)
    spike     the position jumps by VALUE rad                   velocity limit, position window
    stuck     the encoder stays at its last value               plausibility ("encoder stuck")
    overload  the force reads VALUE N                           force limit

A fault is active on the cycles ``k`` whose time ``k Ts`` lies in
``[at_s, at_s + duration_s)``, and always on at least one cycle (the first at or
after ``at_s``).  The cycle is the wrapper's own count of ``write`` calls since
``start`` (one per period, in the loop and in a robot process alike), so a run
and its faults are reproducible.  ``duration_s`` defaults to one sample for a
spike and to the rest of the run for every other kind (a broken sensor stays
broken).

The CLI spelling (``forcekit robot-sim --fault SPEC``), read by :func:`parse_fault`::

    SPEC     := KIND "@" TIME [":" VALUE] ["/" DURATION] ["#" JOINT]
    KIND     := dropout | nan | spike | stuck | overload
    TIME     := seconds, a number >= 0 with an optional unit "s" or "ms"
    DURATION := the same (default: one sample for a spike, else to the end)
    VALUE    := spike: the jump (rad, required); overload: the force (N, required);
                nan: the channel, "position" (default) or "force"; dropout, stuck: none
    JOINT    := the joint's index (default 0)

e.g. ``nan@2.0``, ``nan@2:force``, ``spike@1.5:0.5``, ``dropout@1s/50ms``,
``overload@0.8:120``, ``stuck@0.1#1``.

References
----------
Franka Robotics, libfranka: communication and sensor errors stop the robot;
Avizienis et al. 2004, "Basic concepts and taxonomy of dependable and secure
computing" (fault injection to test error detection).
"""

from __future__ import annotations

import math
import re
from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

from .._core.errors import ParameterError
from ._backend import RobotBackend

__all__ = ["InjectedFault", "SensorFaults", "FAULT_KINDS", "parse_fault", "parse_faults"]

#: The injectable sensor faults and what each does.
FAULT_KINDS = {
    "dropout": "read() returns False: no fresh measurement",
    "nan": "the position (or force) reads NaN",
    "spike": "the position jumps by value rad",
    "stuck": "the encoder stays at its last value",
    "overload": "the force reads value N",
}
_CHANNELS = ("position", "force")
_GRAMMAR = "KIND@TIME[:VALUE][/DURATION][#JOINT], e.g. 'spike@1.5:0.5' or 'dropout@1s/50ms'"
_EPS = 1e-9      # cycles: k Ts = at_s within rounding is the fault's first cycle


@dataclass(frozen=True)
class InjectedFault:
    """One sensor fault: ``kind`` from ``at_s`` (s) for ``duration_s`` (s).

    Parameters
    ----------
    kind : {'dropout', 'nan', 'spike', 'stuck', 'overload'}
    at_s : float
        Start (s of the run, >= 0).
    duration_s : float, optional
        How long it lasts (s, >= 0; at least one sample).  Default: one sample
        for a spike, the rest of the run otherwise.
    value : float
        The spike's jump (rad) or the overload's force reading (N); unused otherwise.
    joint : int
        Which joint's sensor fails.
    channel : {'position', 'force'}
        The reading a ``nan`` fault spoils (the others have theirs: spike and
        stuck the position, overload the force).
    """

    kind: str
    at_s: float
    duration_s: float | None = None
    value: float = math.nan
    joint: int = 0
    channel: str = "position"

    def __post_init__(self) -> None:
        if self.kind not in FAULT_KINDS:
            raise ParameterError(f"InjectedFault.kind = {self.kind!r}: expected one of "
                                 f"{', '.join(FAULT_KINDS)}")
        at = _seconds("InjectedFault.at_s", self.at_s)
        object.__setattr__(self, "at_s", at)
        duration = self.duration_s
        if duration is None:
            duration = 0.0 if self.kind == "spike" else math.inf
        object.__setattr__(self, "duration_s", _seconds("InjectedFault.duration_s", duration,
                                                        allow_inf=True))
        if isinstance(self.joint, bool) or not isinstance(self.joint, int | np.integer) or self.joint < 0:
            raise ParameterError(f"InjectedFault.joint = {self.joint!r}: expected a joint index >= 0")
        object.__setattr__(self, "joint", int(self.joint))
        if self.channel not in _CHANNELS:
            raise ParameterError(f"InjectedFault.channel = {self.channel!r}: expected 'position' "
                                 "or 'force'")
        if self.kind in ("spike", "overload"):
            value = self.value
            if isinstance(value, bool) or not isinstance(value, int | float | np.number) \
                    or not math.isfinite(value):
                what = "jump (rad)" if self.kind == "spike" else "force reading (N)"
                raise ParameterError(f"InjectedFault.value = {value!r} for a {self.kind}: expected "
                                     f"a finite {what}")
            object.__setattr__(self, "value", float(value))

    def cycles(self, Ts: float) -> tuple[int, float]:
        """(first cycle, end cycle, exclusive; inf for the rest of the run) at period ``Ts``."""
        first = math.ceil(self.at_s / Ts - _EPS)
        if math.isinf(self.duration_s):
            return first, math.inf
        return first, first + max(1, math.ceil(self.duration_s / Ts - _EPS))

    def to_dict(self) -> dict:
        out = {"kind": self.kind, "at_s": self.at_s,
               "duration_s": self.duration_s if math.isfinite(self.duration_s) else None,
               "joint": self.joint}
        if self.kind in ("spike", "overload"):
            out["value"] = self.value
        if self.kind == "nan":
            out["channel"] = self.channel
        return out


def _seconds(name: str, x, allow_inf: bool = False) -> float:
    if isinstance(x, bool) or not isinstance(x, int | float | np.number):
        raise ParameterError(f"{name} = {x!r}: expected a number of seconds >= 0")
    x = float(x)
    if math.isnan(x) or x < 0 or (math.isinf(x) and not allow_inf):
        raise ParameterError(f"{name} = {x!r}: expected a finite number of seconds >= 0")
    return x


class SensorFaults(RobotBackend):
    """``backend`` with ``faults`` injected into its measurements.

    Every other call (``start``, ``write``, ``stop``, ``warm_up``) and attribute
    (``states``, ``events``, ...) is the wrapped backend's.

    Attributes
    ----------
    injected : dict
        Cycles on which each fault acted, by its index in ``faults``.
    cycle : int
        Cycles written since ``start``.
    """

    def __init__(self, backend: RobotBackend, faults: Iterable[InjectedFault | str]) -> None:
        if not isinstance(backend, RobotBackend):
            raise ParameterError(f"backend = {backend!r}: expected a RobotBackend "
                                 "(e.g. forcekit.runtime.SimulatedJoint)")
        faults = tuple(parse_fault(f) if isinstance(f, str) else f for f in faults)
        for f in faults:
            if not isinstance(f, InjectedFault):
                raise ParameterError(f"fault {f!r}: expected an InjectedFault or its spelling "
                                     f"{_GRAMMAR}")
            if f.joint >= backend.n_joints:
                raise ParameterError(f"fault {f!r}: joint {f.joint} of a backend with "
                                     f"{backend.n_joints} joint(s)")
        self.backend, self.faults = backend, faults
        self.n_joints = backend.n_joints
        self.provides_true_state = backend.provides_true_state
        self._layout = backend.layout
        self._windows: list[tuple[int, float]] = []
        self.injected = {i: 0 for i in range(len(faults))}
        self.cycle = 0
        self._last_q = [math.nan] * self.n_joints     # the encoder's last value, per joint
        self._frozen: dict[int, float] = {}           # stuck fault -> the value it froze at

    @property
    def layout(self):
        return self._layout

    def __getattr__(self, name):               # states, events, world ... of the wrapped backend
        if name.startswith("_") or name in ("backend", "faults"):
            raise AttributeError(name)
        return getattr(self.backend, name)

    def start(self, Ts: float, n_cycles: int) -> None:
        self.backend.start(Ts, n_cycles)
        self._windows = [f.cycles(Ts) for f in self.faults]
        self.injected = {i: 0 for i in range(len(self.faults))}
        self.cycle = 0
        self._last_q = [math.nan] * self.n_joints
        self._frozen = {}

    def warm_up(self) -> None:
        self.backend.warm_up()

    def read(self, m: np.ndarray) -> bool:
        fresh = bool(self.backend.read(m))
        k, layout = self.cycle, self._layout
        for i, (fault, (first, end)) in enumerate(zip(self.faults, self._windows, strict=True)):
            j = fault.joint
            qi = layout.position.start + j
            if not first <= k < end:
                continue
            self.injected[i] += 1
            kind = fault.kind
            if kind == "dropout":
                fresh = False
            elif kind == "nan":
                m[qi if fault.channel == "position" else layout.force.start + j] = math.nan
            elif kind == "spike":
                m[qi] += fault.value
            elif kind == "stuck":
                if i not in self._frozen:      # the last value before the fault (or the first one)
                    last = self._last_q[j]
                    self._frozen[i] = float(m[qi]) if math.isnan(last) else last
                m[qi] = self._frozen[i]
            else:                              # overload
                m[layout.force.start + j] = fault.value
        for j in range(self.n_joints):
            self._last_q[j] = float(m[layout.position.start + j])
        return fresh

    def write(self, torque) -> None:
        self.backend.write(torque)
        self.cycle += 1

    def stop(self) -> None:
        self.backend.stop()


_SPEC = re.compile(r"(?P<kind>[a-z]+)@(?P<at>[^:/#]+)(?::(?P<value>[^/#]+))?"
                   r"(?:/(?P<duration>[^#]+))?(?:#(?P<joint>.+))?")
_TIME = re.compile(r"(?P<x>[0-9]*\.?[0-9]+(?:[eE][-+]?[0-9]+)?)\s*(?P<unit>ms|s)?")


def _time(text: str, part: str, spec: str) -> float:
    match = _TIME.fullmatch(part.strip())
    if match is None:
        raise ParameterError(f"fault {spec!r}: {text} {part!r} is not a time; expected seconds "
                             "(a number >= 0, optionally with 's' or 'ms')")
    x = float(match["x"])
    return x * 1e-3 if match["unit"] == "ms" else x


def parse_fault(spec: str) -> InjectedFault:
    """The :class:`InjectedFault` of a CLI spelling ``KIND@TIME[:VALUE][/DURATION][#JOINT]``.

    See the module docstring for the grammar; a ParameterError names the bad text.
    """
    if not isinstance(spec, str):
        raise ParameterError(f"fault {spec!r}: expected a string {_GRAMMAR}")
    match = _SPEC.fullmatch(spec.strip())
    if match is None:
        raise ParameterError(f"fault {spec!r}: expected {_GRAMMAR}")
    kind = match["kind"]
    if kind not in FAULT_KINDS:
        raise ParameterError(f"fault {spec!r}: unknown kind {kind!r}; expected one of "
                             f"{', '.join(FAULT_KINDS)}")
    at = _time("time", match["at"], spec)
    duration = None if match["duration"] is None else _time("duration", match["duration"], spec)
    kw = {}
    value = match["value"]
    if kind in ("spike", "overload"):
        what = "a jump in rad" if kind == "spike" else "a force reading in N"
        if value is None:
            raise ParameterError(f"fault {spec!r}: a {kind} needs its value, {what} "
                                 f"(e.g. '{kind}@{match['at']}:{'0.5' if kind == 'spike' else '100'}')")
        try:
            x = float(value)
        except ValueError:
            x = math.nan
        if not math.isfinite(x):
            raise ParameterError(f"fault {spec!r}: value {value!r} is not a finite number; "
                                 f"expected {what}")
        kw["value"] = x
    elif kind == "nan":
        if value is not None:
            if value.strip() not in _CHANNELS:
                raise ParameterError(f"fault {spec!r}: channel {value!r}; expected 'position' "
                                     "or 'force'")
            kw["channel"] = value.strip()
    elif value is not None:
        raise ParameterError(f"fault {spec!r}: a {kind} takes no value (got {value!r}); "
                             f"expected {kind}@TIME[/DURATION][#JOINT]")
    if match["joint"] is not None:
        joint = match["joint"].strip()
        if not joint.isdigit():
            raise ParameterError(f"fault {spec!r}: joint {joint!r}; expected a joint index >= 0")
        kw["joint"] = int(joint)
    return InjectedFault(kind, at, duration, **kw)


def parse_faults(specs: Iterable[str]) -> tuple[InjectedFault, ...]:
    """:func:`parse_fault` of each spelling."""
    return tuple(parse_fault(s) for s in specs)
