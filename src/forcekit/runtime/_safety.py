"""The safety supervisor of the fixed-rate loop: limits, a latched fault, a safe command.

The supervisor wraps any controller (as Gymnasium's action wrappers do): it
sees every measurement before the controller and every command after it.

* **Saturation and slew-rate limit** of the torque command: clipped, not a fault.
* **Protective stop** (a latched :class:`Fault`; the loop then commands zero
  torque, stops the robot and ends): measured force above its limit, measured
  motor position outside its window, motor velocity (a backward difference of
  the measured position: the robot measures no velocity) above its limit, a
  command that is not finite.
* **Task-space force limits** (a backend whose layout has a six-axis wrench):
  the magnitude of the RAW measured wrench's force part ``|(Fx, Fy, Fz)|``
  above :attr:`SafetyLimits.wrench_force`, or of its torque part above
  :attr:`SafetyLimits.wrench_torque`, is the fault "force limit".  The loop
  checks it every cycle before the law runs, so the cycle whose reading breaks
  the limit is the one that commands zero torque and stops the robot.  The
  reading is the sensor's own (sensor frame, tool gravity and inertia
  included, as on a real arm): set the limit above the tool's weight.  A
  wrench with a non-finite component is a non-finite reading like a joint's
  (below): the whole measurement is held, the dropout counted, and the stale
  watchdog stops the robot after ``stale_cycles`` of them; an infinite
  component is no force-limit trip (it is a sensor fault, not a force).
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

With ``n`` joints every limit is checked per joint (a limit given as one
number is every joint's, a tuple gives one per joint), a measurement is one
sample of all joints (a stale or non-finite reading of any joint holds them
all), and the first fault of any joint latches the one fault of the run.

References
----------
Franka Robotics, libfranka: robot limits and the communication-error
behaviour; Gymnasium's ``ClipAction`` wrapper; ISO 10218-1:2011, 5.5.3
(protective stop).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .._core import validate as v
from ..control import check_limits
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
    14: "robot lost",
    15: "robot stopped",
}
#: Codes of the log's ``dropout`` column: what was wrong with the cycle's measurement.
DROPOUT_CODES = {0: "fresh", 1: "stale (no fresh reading)", 2: "non-finite reading"}
_CODE = {kind: code for code, kind in FAULT_CODES.items()}
#: The shortest default io_timeout (s): a scheduler pause of a loaded machine is not a hang.
_IO_TIMEOUT_FLOOR = 0.02


def _per_joint(name: str, value, check):
    """A number, or a tuple of per-joint numbers, each cleaned by ``check``."""
    if isinstance(value, tuple | list | np.ndarray):
        if len(value) == 0:
            raise ParameterError(f"{name} = {value!r}: expected a number or one per joint")
        return tuple(check(f"{name}[{j}]", x) for j, x in enumerate(value))
    return check(name, value)


def _window(name: str, value) -> tuple[float, float]:
    """A position window (low, high) in rad: the laws' own limits check."""
    return check_limits(name, value)


def _joint_value(name: str, value, j: int, n: int):
    """Joint ``j``'s value of a limit that is one number or one per joint."""
    if not isinstance(value, tuple) or (name == "position" and not isinstance(value[0], tuple)):
        return value
    if len(value) != n:
        raise ParameterError(f"SafetyLimits.{name} = {value!r}: {len(value)} values; expected "
                             f"one number for every joint or {n}, one per joint")
    return value[j]


def _count(name: str, value) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < 1:
        raise ParameterError(f"{name} = {value!r}: expected a whole number of cycles >= 1")
    return value


@dataclass(frozen=True)
class SafetyLimits:
    """What the supervisor enforces; the torque, force, position and velocity limits are
    off (inf) by default, the watchdogs on.

    ``torque``, ``torque_rate``, ``force``, ``velocity``, ``stuck_torque``
    and ``position`` are each one value for every joint, or a tuple of one
    value per joint (``position``: a tuple of (low, high) pairs).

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
    wrench_force : float
        Protective stop ("force limit") when the magnitude of the force part
        of the measured six-axis wrench exceeds it (N), > 0; checked only with
        a backend whose layout has a wrench.
    wrench_torque : float
        The same for the magnitude of the wrench's torque part (N m), > 0.
    io_timeout : float, optional
        Longest a backend ``read`` or ``write`` may take with the realtime clock
        (s); default ``(stale_cycles + 1) Ts``, as long as the stale watchdog
        tolerates, but at least 20 ms (a scheduler pause is not a hang).  Beyond it a watchdog thread commands zero torque, stops the
        robot and records "read blocked" (or "write blocked").
    """

    torque: float | tuple[float, ...] = math.inf
    torque_rate: float | tuple[float, ...] = math.inf
    force: float | tuple[float, ...] = math.inf
    position: tuple[float, float] | tuple[tuple[float, float], ...] = (-math.inf, math.inf)
    velocity: float | tuple[float, ...] = math.inf
    stale_cycles: int = 3
    missed_deadlines: int = 5
    stuck_torque: float | tuple[float, ...] | None = None
    stuck_force: float = 1.0
    stuck_cycles: int = 20
    encoder_resolution: float = 0.0
    io_timeout: float | None = None
    wrench_force: float = math.inf
    wrench_torque: float = math.inf

    def __post_init__(self) -> None:
        positive = lambda name, x: v.positive(name, x, allow_inf=True)  # noqa: E731
        for name in ("torque", "torque_rate", "force", "velocity"):
            object.__setattr__(self, name, _per_joint(f"SafetyLimits.{name}", getattr(self, name),
                                                      positive))
        pos = self.position
        per_joint = (isinstance(pos, tuple | list) and len(pos) > 0
                     and all(isinstance(p, tuple | list | np.ndarray) for p in pos))
        object.__setattr__(self, "position", _per_joint("SafetyLimits.position", pos, _window)
                           if per_joint else _window("SafetyLimits.position", pos))
        _count("SafetyLimits.stale_cycles", self.stale_cycles)
        _count("SafetyLimits.missed_deadlines", self.missed_deadlines)
        _count("SafetyLimits.stuck_cycles", self.stuck_cycles)
        if self.stuck_torque is not None:
            object.__setattr__(self, "stuck_torque", _per_joint("SafetyLimits.stuck_torque",
                                                                self.stuck_torque, positive))
        if self.io_timeout is not None:
            object.__setattr__(self, "io_timeout", positive("SafetyLimits.io_timeout", self.io_timeout))
        object.__setattr__(self, "stuck_force", v.positive("SafetyLimits.stuck_force",
                                                           self.stuck_force, allow_inf=True))
        object.__setattr__(self, "encoder_resolution", v.nonnegative(
            "SafetyLimits.encoder_resolution", self.encoder_resolution))
        for name in ("wrench_force", "wrench_torque"):     # one number: the wrench is the tool's
            object.__setattr__(self, name, positive(f"SafetyLimits.{name}", getattr(self, name)))

    @property
    def stuck_torque_effective(self) -> float | tuple[float, ...]:
        """The stuck-encoder torque threshold in force (Nm; inf: the check is off), per joint
        where the torque limits are."""
        if self.stuck_torque is not None:
            return self.stuck_torque
        if isinstance(self.torque, tuple):
            return tuple(0.9 * x for x in self.torque)
        return 0.9 * self.torque

    def joint(self, j: int, n_joints: int) -> dict[str, float | tuple[float, float]]:
        """Joint ``j``'s limits of ``n_joints``: ``torque``, ``torque_rate``, ``force``,
        ``position``, ``velocity`` and ``stuck_torque``, each one number (a window for
        ``position``); ParameterError if a per-joint tuple has not ``n_joints`` values."""
        out = {name: _joint_value(name, getattr(self, name), j, n_joints)
               for name in ("torque", "torque_rate", "force", "position", "velocity")}
        out["stuck_torque"] = _joint_value("stuck_torque", self.stuck_torque_effective, j, n_joints)
        return out

    def io_timeout_for(self, Ts: float) -> float:
        """The backend I/O timeout in force at period ``Ts`` (s)."""
        if self.io_timeout is not None:
            return self.io_timeout
        return max((self.stale_cycles + 1) * Ts, _IO_TIMEOUT_FLOOR)

    def to_dict(self) -> dict:
        """JSON-friendly mapping (inf as None)."""
        def fin(x):
            if isinstance(x, tuple):
                return [fin(y) for y in x]
            return x if math.isfinite(x) else None

        return {"torque": fin(self.torque), "torque_rate": fin(self.torque_rate),
                "force": fin(self.force), "position": fin(self.position),
                "velocity": fin(self.velocity), "stale_cycles": self.stale_cycles,
                "missed_deadlines": self.missed_deadlines,
                "stuck_torque": fin(self.stuck_torque_effective), "stuck_force": fin(self.stuck_force),
                "stuck_cycles": self.stuck_cycles, "encoder_resolution": self.encoder_resolution,
                "io_timeout": None if self.io_timeout is None else fin(self.io_timeout),
                "wrench_force": fin(self.wrench_force), "wrench_torque": fin(self.wrench_torque)}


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
    joint : int or None
        The joint whose limit broke, in a run of several joints (None otherwise).
    """

    kind: str
    cycle: int
    t: float
    value: float = math.nan
    limit: float = math.nan
    message: str = ""
    joint: int | None = None

    @property
    def code(self) -> int:
        """The code stored in the log."""
        return _CODE[self.kind]

    def to_dict(self) -> dict:
        fin = lambda x: x if math.isfinite(x) else None  # noqa: E731
        out = {"kind": self.kind, "code": self.code, "cycle": self.cycle, "t": self.t,
               "value": fin(self.value), "limit": fin(self.limit), "message": self.message}
        if self.joint is not None:
            out["joint"] = self.joint
        return out


class Supervisor:
    """The per-run state of the checks: held measurement, counters, last command, fault.

    Parameters
    ----------
    limits : SafetyLimits
    Ts : float
        Loop period (s).
    n_joints : int
        Number of joints.  With one joint positions, forces and torques are
        numbers; with several, sequences of one per joint (and the torques
        :meth:`command` returns an array).

    Attributes
    ----------
    fault : Fault or None
        The first fault detected; latched for the rest of the run.
    """

    __slots__ = ("limits", "Ts", "n_joints", "fault", "counts", "dropout", "_last_q", "_last_f",
                 "_last_u", "_stale", "_late", "_velocity", "_stuck", "_stuck_q", "_joints",
                 "_last_w", "_wrench_limits")

    def __init__(self, limits: SafetyLimits, Ts: float, n_joints: int = 1) -> None:
        if not isinstance(limits, SafetyLimits):
            raise ParameterError(f"limits = {limits!r}: expected SafetyLimits")
        if isinstance(n_joints, bool) or not isinstance(n_joints, int) or n_joints < 1:
            raise ParameterError(f"n_joints = {n_joints!r}: expected an integer >= 1")
        self.limits = limits
        self.Ts = v.positive("Ts", Ts)
        self.n_joints = n_joints
        self.fault: Fault | None = None
        #: what the watchdogs tolerated: stale reads, non-finite readings, missed periods, overruns
        self.counts = {"stale": 0, "non_finite": 0, "missed": 0, "overruns": 0}
        #: the last measurement's code (:data:`DROPOUT_CODES`)
        self.dropout = 0
        # per joint: (torque, torque step per cycle, force, low, high, velocity, stuck torque)
        self._joints = []
        for j in range(n_joints):
            lim = limits.joint(j, n_joints)
            lo, hi = lim["position"]
            self._joints.append((lim["torque"], lim["torque_rate"] * self.Ts, lim["force"], lo, hi,
                                 lim["velocity"], lim["stuck_torque"]))
        self._last_q, self._last_f = [math.nan] * n_joints, [0.0] * n_joints
        self._last_u = [0.0] * n_joints
        self._stale = self._late = 0
        self._velocity = [0.0] * n_joints
        self._stuck, self._stuck_q = [0] * n_joints, [math.nan] * n_joints
        self._last_w = np.zeros(6)      # the last good wrench (held over a dropout)
        self._wrench_limits = (limits.wrench_force, limits.wrench_torque)

    @property
    def velocity(self) -> float | tuple[float, ...]:
        """The latest backward-difference velocity estimate (rad/s), per joint with several."""
        return self._velocity[0] if self.n_joints == 1 else tuple(self._velocity)

    def _trip(self, kind: str, cycle: int, t: float, value: float, limit: float, message: str,
              joint: int | None = None) -> bool:
        if self.fault is None:
            if joint is not None and self.n_joints > 1:
                message = f"joint {joint}: {message}"
            else:
                joint = None
            self.fault = Fault(kind, cycle, t, float(value), float(limit), message, joint)
        return True

    def _joint_values(self, what: str, values) -> list[float]:
        if self.n_joints == 1:
            return [values]
        if len(values) != self.n_joints:
            raise ParameterError(f"{what}: {len(values)} values; expected {self.n_joints}, one per joint")
        if type(values) is list:            # the loop's own lists of floats (from tolist())
            return values
        if isinstance(values, np.ndarray):
            return values.tolist()          # Python floats, at C speed
        return list(map(float, values))

    def _out(self, values: list[float]):
        return values[0] if self.n_joints == 1 else list(values)

    def measurement(self, cycle: int, t: float, position, force, fresh: bool, wrench=None):
        """Check one measurement; returns (position, force) to give the controller.

        A stale or non-finite measurement (of any joint, or of the wrench) is
        replaced by the last good one (counted by the watchdog); a limit broken
        latches :attr:`fault`.  ``wrench``, with a backend whose layout has one,
        is the measurement vector's six wrench slots (a view, N and N m): its
        force and torque magnitudes are checked against
        :attr:`SafetyLimits.wrench_force` / ``wrench_torque``, and when the
        measurement is held the last good wrench is written back into it.
        """
        one = self.n_joints == 1
        if one:                         # the common case without building lists
            finite = math.isfinite(position) and math.isfinite(force)
        else:
            qs = self._joint_values("positions", position)
            fs = self._joint_values("forces", force)
            finite = all(map(math.isfinite, qs)) and all(map(math.isfinite, fs))
        if wrench is not None:
            ws = wrench.tolist()
            finite = finite and all(map(math.isfinite, ws))
        if not (fresh and finite):
            lim = self.limits
            self.dropout = 1 if not fresh else 2
            self.counts["stale" if not fresh else "non_finite"] += 1
            self._stale += 1
            if self._stale > lim.stale_cycles:
                self._trip("stale measurement", cycle, t, self._stale, lim.stale_cycles,
                           f"{self._stale} consecutive cycles without a fresh, finite measurement "
                           f"(tolerated: {lim.stale_cycles})")
            if math.isnan(self._last_q[0]):
                self._trip("stale measurement", cycle, t, math.nan, math.nan,
                           "no valid measurement to start from")
            if wrench is not None:
                wrench[:] = self._last_w
            return self._out(self._last_q), self._out(self._last_f)
        self._stale = 0
        self.dropout = 0
        if one:
            self._check_joint(0, position, force, cycle, t)
        else:
            for j in range(self.n_joints):
                self._check_joint(j, qs[j], fs[j], cycle, t)
        if wrench is not None:
            self._last_w[:] = ws
            self._check_wrench(ws, cycle, t)
        return position, force

    def _check_wrench(self, w: list[float], cycle: int, t: float) -> None:
        """The task-space force limits on the raw wrench's force and torque magnitudes."""
        force_limit, torque_limit = self._wrench_limits
        f = math.sqrt(w[0] * w[0] + w[1] * w[1] + w[2] * w[2])
        if f > force_limit:
            self._trip("force limit", cycle, t, f, force_limit,
                       f"measured wrench force |F| = {f:.6g} N exceeds the limit {force_limit:g} N "
                       "(SafetyLimits.wrench_force)")
        tau = math.sqrt(w[3] * w[3] + w[4] * w[4] + w[5] * w[5])
        if tau > torque_limit:
            self._trip("force limit", cycle, t, tau, torque_limit,
                       f"measured wrench torque |T| = {tau:.6g} N m exceeds the limit "
                       f"{torque_limit:g} N m (SafetyLimits.wrench_torque)")

    @property
    def wrench(self) -> np.ndarray:
        """The last good wrench measurement (6,) (N, N m; zeros before the first)."""
        return self._last_w.copy()

    def _check_joint(self, j: int, q: float, f: float, cycle: int, t: float) -> None:
        """Joint ``j``'s velocity estimate and its force, position and velocity limits."""
        _, _, force_limit, lo, hi, velocity_limit, _ = self._joints[j]
        if not math.isnan(self._last_q[j]):
            self._velocity[j] = (q - self._last_q[j]) / self.Ts
        self._last_q[j], self._last_f[j] = q, f
        if abs(f) > force_limit:
            self._trip("force limit", cycle, t, f, force_limit,
                       f"measured force {f:.6g} N exceeds the limit {force_limit:g} N", j)
        if not lo <= q <= hi:
            self._trip("position limit", cycle, t, q, lo if q < lo else hi,
                       f"measured position {q:.6g} rad is outside [{lo:g}, {hi:g}] rad", j)
        w = self._velocity[j]
        if abs(w) > velocity_limit:
            self._trip("velocity limit", cycle, t, w, velocity_limit,
                       f"motor velocity {w:.6g} rad/s (difference of measured "
                       f"positions) exceeds the limit {velocity_limit:g} rad/s", j)

    def command(self, cycle: int, t: float, u):
        """The torque to apply (Nm): ``u`` saturated and slew-limited; 0 once faulted.

        With several joints ``u`` is one torque per joint and the result an array.
        """
        n = self.n_joints
        if n == 1:
            if self.fault is not None:
                return 0.0
            if not math.isfinite(u):
                self._trip("invalid command", cycle, t, u, math.nan,
                           f"the controller returned {u!r}: expected a finite torque (Nm)")
                return 0.0
            return self._limit(0, u)
        if self.fault is not None:
            return np.zeros(n)
        us = self._joint_values("torques", u)
        for j, x in enumerate(us):      # all refused before any joint's state moves
            if not math.isfinite(x):
                self._trip("invalid command", cycle, t, x, math.nan,
                           f"the controller returned {x!r}: expected a finite torque (Nm)", j)
                return np.zeros(n)
        return np.array([self._limit(j, x) for j, x in enumerate(us)])

    def _limit(self, j: int, u: float) -> float:
        """Joint ``j``'s saturation, then its slew-rate limit from the last command."""
        torque_limit, du = self._joints[j][0], self._joints[j][1]
        u = min(max(u, -torque_limit), torque_limit)
        last = self._last_u[j]
        u = min(max(u, last - du), last + du)
        self._last_u[j] = u
        return u

    def plausibility(self, cycle: int, t: float, position, force, torque) -> None:
        """The stuck-encoder check, after the cycle's torque is known (fresh measurements only)."""
        if self.dropout or self.fault is not None:
            return                      # a held reading is frozen by construction: no evidence
        if self.n_joints == 1:
            self._stuck_joint(0, position, force, torque, cycle, t)
            return
        qs = self._joint_values("positions", position)
        fs = self._joint_values("forces", force)
        us = self._joint_values("torques", torque)
        for j in range(self.n_joints):
            if self._stuck_joint(j, qs[j], fs[j], us[j], cycle, t):
                return

    def _stuck_joint(self, j: int, q: float, f: float, u: float, cycle: int, t: float) -> bool:
        """Joint ``j``'s stuck-encoder streak; True if it tripped."""
        lim = self.limits
        stuck_torque = self._joints[j][6]
        if abs(u) < stuck_torque or abs(f) > lim.stuck_force:
            self._stuck[j] = 0
            return False
        if self._stuck[j] == 0 or abs(q - self._stuck_q[j]) > lim.encoder_resolution:
            self._stuck[j], self._stuck_q[j] = 1, q             # (re)start the streak here
            return False
        self._stuck[j] += 1
        if self._stuck[j] <= lim.stuck_cycles:
            return False
        return self._trip("encoder stuck", cycle, t, q, lim.encoder_resolution,
                          f"{self._stuck[j]} cycles of torque >= {stuck_torque:g} Nm with no contact "
                          f"force (|F| <= {lim.stuck_force:g} N) and the measured position within "
                          f"{lim.encoder_resolution:g} rad of {self._stuck_q[j]:.6g} rad: a free joint "
                          "must move; the encoder is taken as stuck", j)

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
