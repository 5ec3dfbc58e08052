"""The safety supervisor of the fixed-rate loop: limits, a latched fault, a safe command.

The supervisor wraps any controller (as Gymnasium's action wrappers do): it
sees every measurement before the controller and every command after it.

* **Saturation and slew-rate limit** of the torque command: clipped, not a fault.
* **Protective stop** (a latched :class:`Fault`; the loop then commands zero
  torque, stops the robot and ends): measured force above its limit, measured
  motor position outside its window, motor velocity (a backward difference of
  the measured position: the robot measures no velocity) above its limit, a
  command that is not finite.
* **Watchdogs**: too many consecutive cycles without a fresh, finite
  measurement (libfranka stops after consecutive lost packets); too many
  consecutive periods missed by overruns (the loop skips a missed period, it
  never catches up: see :func:`~forcekit.runtime.run_loop`); a backend read or
  write that blocks longer than :attr:`SafetyLimits.io_timeout` (watched by a
  thread of the loop, which commands zero torque and stops the robot at once).
* **Plausibility** (a stuck encoder): a large torque held for many cycles
  while the measured position does not move and no contact force explains why.
  Newton's law forbids it on a free joint, so the encoder (or its cable) is
  taken as stuck.
* **Dropouts** that the watchdogs tolerate (a stale read, a single NaN) are
  counted and reported (:attr:`Supervisor.counts`), never silent.

References
----------
Franka Robotics, libfranka: robot limits and the communication-error
behaviour; Gymnasium's ``ClipAction`` wrapper; ISO 10218-1:2011, 5.5.3
(protective stop).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from .._core import validate as v
from .._core.errors import ParameterError

__all__ = ["SafetyLimits", "Fault", "Supervisor", "FAULT_CODES", "DROPOUT_CODES"]

#: Fault kinds by the code stored in the log's ``fault`` column (0: none).
FAULT_CODES = {
    1: "force limit",
    2: "position limit",
    3: "velocity limit",
    4: "stale measurement",
    5: "missed deadlines",
    6: "invalid command",
    7: "interrupted",
    8: "backend error",
    9: "controller error",
    10: "encoder stuck",
    11: "read blocked",
    12: "write blocked",
    13: "log error",
}
#: Codes of the log's ``dropout`` column: what was wrong with the cycle's measurement.
DROPOUT_CODES = {0: "fresh", 1: "stale (no fresh reading)", 2: "non-finite reading"}
_CODE = {kind: code for code, kind in FAULT_CODES.items()}
#: The shortest default io_timeout (s): a scheduler pause of a loaded machine is not a hang.
_IO_TIMEOUT_FLOOR = 0.02


def _count(name: str, value) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < 1:
        raise ParameterError(f"{name} = {value!r}: expected a whole number of cycles >= 1")
    return value


@dataclass(frozen=True)
class SafetyLimits:
    """What the supervisor enforces; the torque, force, position and velocity limits are
    off (inf) by default, the watchdogs on.

    Parameters
    ----------
    torque : float
        Saturation of the torque command (Nm), > 0.
    torque_rate : float
        Largest change of the command per second (Nm/s), > 0.
    force : float
        Protective stop when the measured force magnitude exceeds it (N), > 0.
    position : (float, float)
        Window of the measured motor position (rad); outside it: protective stop.
    velocity : float
        Protective stop when the motor velocity, estimated by a backward
        difference of the measured position, exceeds it in magnitude (rad/s).
    stale_cycles : int
        Consecutive cycles without a fresh, finite measurement tolerated
        (the last good one is held meanwhile); one more is a protective stop.
    missed_deadlines : int
        Consecutive periods missed (skipped after overruns) tolerated; one more
        is a protective stop.  An overrun of two and a half periods misses two.
    stuck_torque : float, optional
        Torque magnitude (Nm) above which a motionless encoder is implausible;
        default 0.9 ``torque`` (off while ``torque`` is inf).  Set it above the
        motor's static friction.
    stuck_force : float
        Measured force magnitude (N) below which the arm is taken to be free (no
        contact holds it still).
    stuck_cycles : int
        Consecutive cycles of such torque, with the measured position within
        ``encoder_resolution`` of where the streak started, tolerated; one more
        is a protective stop ("encoder stuck").
    encoder_resolution : float
        Position change (rad) that counts as motion (0: any change).
    io_timeout : float, optional
        Longest a backend ``read`` or ``write`` may take with the realtime clock
        (s); default ``(stale_cycles + 1) Ts``, as long as the stale watchdog
        tolerates, but at least 20 ms (a scheduler pause is not a hang).  Beyond it a watchdog thread commands zero torque, stops the
        robot and records "read blocked" (or "write blocked").
    """

    torque: float = math.inf
    torque_rate: float = math.inf
    force: float = math.inf
    position: tuple[float, float] = (-math.inf, math.inf)
    velocity: float = math.inf
    stale_cycles: int = 3
    missed_deadlines: int = 5
    stuck_torque: float | None = None
    stuck_force: float = 1.0
    stuck_cycles: int = 20
    encoder_resolution: float = 0.0
    io_timeout: float | None = None

    def __post_init__(self) -> None:
        for name in ("torque", "torque_rate", "force", "velocity"):
            object.__setattr__(self, name, v.positive(f"SafetyLimits.{name}", getattr(self, name),
                                                      allow_inf=True))
        try:
            lo, hi = (v.real("SafetyLimits.position", x, allow_inf=True) for x in self.position)
        except (TypeError, ValueError):
            raise ParameterError(f"SafetyLimits.position = {self.position!r}: expected "
                                 "(low, high) in rad") from None
        if not lo < hi:
            raise ParameterError(f"SafetyLimits.position = {(lo, hi)}: expected low < high")
        object.__setattr__(self, "position", (lo, hi))
        _count("SafetyLimits.stale_cycles", self.stale_cycles)
        _count("SafetyLimits.missed_deadlines", self.missed_deadlines)
        _count("SafetyLimits.stuck_cycles", self.stuck_cycles)
        for name in ("stuck_torque", "io_timeout"):
            if getattr(self, name) is not None:
                object.__setattr__(self, name, v.positive(f"SafetyLimits.{name}", getattr(self, name),
                                                          allow_inf=True))
        object.__setattr__(self, "stuck_force", v.positive("SafetyLimits.stuck_force",
                                                           self.stuck_force, allow_inf=True))
        object.__setattr__(self, "encoder_resolution", v.nonnegative(
            "SafetyLimits.encoder_resolution", self.encoder_resolution))

    @property
    def stuck_torque_effective(self) -> float:
        """The stuck-encoder torque threshold in force (Nm; inf: the check is off)."""
        if self.stuck_torque is not None:
            return self.stuck_torque
        return 0.9 * self.torque

    def io_timeout_for(self, Ts: float) -> float:
        """The backend I/O timeout in force at period ``Ts`` (s)."""
        if self.io_timeout is not None:
            return self.io_timeout
        return max((self.stale_cycles + 1) * Ts, _IO_TIMEOUT_FLOOR)

    def to_dict(self) -> dict:
        """JSON-friendly mapping (inf as None)."""
        fin = lambda x: x if math.isfinite(x) else None  # noqa: E731
        return {"torque": fin(self.torque), "torque_rate": fin(self.torque_rate),
                "force": fin(self.force), "position": [fin(x) for x in self.position],
                "velocity": fin(self.velocity), "stale_cycles": self.stale_cycles,
                "missed_deadlines": self.missed_deadlines,
                "stuck_torque": fin(self.stuck_torque_effective), "stuck_force": fin(self.stuck_force),
                "stuck_cycles": self.stuck_cycles, "encoder_resolution": self.encoder_resolution,
                "io_timeout": None if self.io_timeout is None else fin(self.io_timeout)}


@dataclass(frozen=True)
class Fault:
    """Why the loop made a protective stop.

    Attributes
    ----------
    kind : str
        One of :data:`FAULT_CODES`' values.
    cycle : int
        The cycle at which it was detected.
    t : float
        Loop time (s) of that cycle.
    value, limit : float
        The offending quantity and the limit it broke (nan where not applicable).
    message : str
        One line for people.
    """

    kind: str
    cycle: int
    t: float
    value: float = math.nan
    limit: float = math.nan
    message: str = ""

    @property
    def code(self) -> int:
        """The code stored in the log."""
        return _CODE[self.kind]

    def to_dict(self) -> dict:
        fin = lambda x: x if math.isfinite(x) else None  # noqa: E731
        return {"kind": self.kind, "code": self.code, "cycle": self.cycle, "t": self.t,
                "value": fin(self.value), "limit": fin(self.limit), "message": self.message}


class Supervisor:
    """The per-run state of the checks: held measurement, counters, last command, fault.

    Parameters
    ----------
    limits : SafetyLimits
    Ts : float
        Loop period (s).

    Attributes
    ----------
    fault : Fault or None
        The first fault detected; latched for the rest of the run.
    """

    __slots__ = ("limits", "Ts", "fault", "counts", "dropout", "_last_q", "_last_f", "_last_u",
                 "_stale", "_late", "_velocity", "_stuck", "_stuck_q", "_stuck_torque")

    def __init__(self, limits: SafetyLimits, Ts: float) -> None:
        if not isinstance(limits, SafetyLimits):
            raise ParameterError(f"limits = {limits!r}: expected SafetyLimits")
        self.limits = limits
        self.Ts = v.positive("Ts", Ts)
        self.fault: Fault | None = None
        #: what the watchdogs tolerated: stale reads, non-finite readings, missed periods, overruns
        self.counts = {"stale": 0, "non_finite": 0, "missed": 0, "overruns": 0}
        #: the last measurement's code (:data:`DROPOUT_CODES`)
        self.dropout = 0
        self._last_q, self._last_f, self._last_u = math.nan, 0.0, 0.0
        self._stale = self._late = 0
        self._velocity = 0.0
        self._stuck, self._stuck_q = 0, math.nan
        self._stuck_torque = limits.stuck_torque_effective

    @property
    def velocity(self) -> float:
        """The latest backward-difference velocity estimate (rad/s)."""
        return self._velocity

    def _trip(self, kind: str, cycle: int, t: float, value: float, limit: float, message: str) -> bool:
        if self.fault is None:
            self.fault = Fault(kind, cycle, t, float(value), float(limit), message)
        return True

    def measurement(self, cycle: int, t: float, position: float, force: float, fresh: bool):
        """Check one measurement; returns (position, force) to give the controller.

        A stale or non-finite measurement is replaced by the last good one
        (counted by the watchdog); a limit broken latches :attr:`fault`.
        """
        lim = self.limits
        finite = math.isfinite(position) and math.isfinite(force)
        good = fresh and finite
        if not good:
            self.dropout = 1 if not fresh else 2
            self.counts["stale" if not fresh else "non_finite"] += 1
            self._stale += 1
            if self._stale > lim.stale_cycles:
                self._trip("stale measurement", cycle, t, self._stale, lim.stale_cycles,
                           f"{self._stale} consecutive cycles without a fresh, finite measurement "
                           f"(tolerated: {lim.stale_cycles})")
            if math.isnan(self._last_q):
                self._trip("stale measurement", cycle, t, math.nan, math.nan,
                           "no valid measurement to start from")
            return self._last_q, self._last_f
        self._stale = 0
        self.dropout = 0
        if not math.isnan(self._last_q):
            self._velocity = (position - self._last_q) / self.Ts
        self._last_q, self._last_f = position, force
        if abs(force) > lim.force:
            self._trip("force limit", cycle, t, force, lim.force,
                       f"measured force {force:.6g} N exceeds the limit {lim.force:g} N")
        lo, hi = lim.position
        if not lo <= position <= hi:
            self._trip("position limit", cycle, t, position, lo if position < lo else hi,
                       f"measured position {position:.6g} rad is outside [{lo:g}, {hi:g}] rad")
        if abs(self._velocity) > lim.velocity:
            self._trip("velocity limit", cycle, t, self._velocity, lim.velocity,
                       f"motor velocity {self._velocity:.6g} rad/s (difference of measured "
                       f"positions) exceeds the limit {lim.velocity:g} rad/s")
        return position, force

    def command(self, cycle: int, t: float, u: float) -> float:
        """The torque to apply (Nm): ``u`` saturated and slew-limited; 0 once faulted."""
        if self.fault is not None:
            return 0.0
        if not math.isfinite(u):
            self._trip("invalid command", cycle, t, u, math.nan,
                       f"the controller returned {u!r}: expected a finite torque (Nm)")
            return 0.0
        lim = self.limits
        u = min(max(u, -lim.torque), lim.torque)
        du = lim.torque_rate * self.Ts
        u = min(max(u, self._last_u - du), self._last_u + du)
        self._last_u = u
        return u

    def plausibility(self, cycle: int, t: float, position: float, force: float, torque: float) -> None:
        """The stuck-encoder check, after the cycle's torque is known (fresh measurements only)."""
        lim = self.limits
        if self.dropout or self.fault is not None:
            return                      # a held reading is frozen by construction: no evidence
        if abs(torque) < self._stuck_torque or abs(force) > lim.stuck_force:
            self._stuck = 0
            return
        if self._stuck == 0 or abs(position - self._stuck_q) > lim.encoder_resolution:
            self._stuck, self._stuck_q = 1, position        # (re)start the streak here
            return
        self._stuck += 1
        if self._stuck > lim.stuck_cycles:
            self._trip("encoder stuck", cycle, t, position, lim.encoder_resolution,
                       f"{self._stuck} cycles of torque >= {self._stuck_torque:g} Nm with no contact "
                       f"force (|F| <= {lim.stuck_force:g} N) and the measured position within "
                       f"{lim.encoder_resolution:g} rad of {self._stuck_q:.6g} rad: a free joint must "
                       "move; the encoder is taken as stuck")

    def deadline(self, cycle: int, t: float, missed: int) -> None:
        """Count the periods missed just before this cycle (0 if it started on time)."""
        if missed > 0:
            self.counts["missed"] += missed
            self.counts["overruns"] += 1
            self._late += missed
            if self._late > self.limits.missed_deadlines:
                self._trip("missed deadlines", cycle, t, self._late, self.limits.missed_deadlines,
                           f"{self._late} consecutive periods missed by overruns (last overrun "
                           f"skipped {missed}; tolerated: {self.limits.missed_deadlines})")
        else:
            self._late = 0

    def stop(self, kind: str, cycle: int, t: float, message: str) -> None:
        """Latch a fault from outside the checks (interrupt, backend error)."""
        self._trip(kind, cycle, t, math.nan, math.nan, message)
