"""The fixed-rate loop: the simulator's controller object stepped against a robot backend.

Each cycle, in period slot j (loop time ``t = j Ts``)::

    wait for the deadline t0 + j Ts         (realtime clock: sleep, then spin)
    fresh = backend.read(m)                 measured positions and forces (and wrench)
    supervisor checks the measurement       limits, task-space force limits, watchdog
    u = controller.step(state, m)           the very same step() the simulator calls
    torque = supervisor.command(u)          saturation, slew-rate limit, plausibility
    backend.write(torque); log the cycle

**Joints.** The backend's ``n_joints`` (1 unless it says otherwise) sizes the
measurement (:class:`~forcekit.control.SignalLayout`, filled through its one
builder), the torques (a float for one joint, an array of ``n`` for several:
the law returns a float, an array or a :class:`~forcekit.control.Command`),
the supervisor's per-joint limits and the log's channels (``position[j]``,
``force[j]``, ``reference[j]``, ``command[j]``, ``torque[j]``; with one joint
the names stay ``position``, ``force``, ...).  A stop writes zero to every joint.

**Wrench.** With a backend whose layout has a six-axis wrench, the raw
measured wrench goes to the supervisor every cycle before the law runs (its
task-space force limits: :attr:`~forcekit.runtime.SafetyLimits.wrench_force`
and ``wrench_torque``), and the log gains the columns ``wrench.Fx`` ...
``wrench.Tz`` after the others (:func:`log_columns` with ``wrench=True``), so
the columns of a run without a wrench, and the logs written before, are as
they were.

**Before the clock starts** every first-call cost is paid: the controller is
stepped a few times on a throw-away state (compiled kernels loaded), the
backend's :meth:`~forcekit.runtime.RobotBackend.warm_up` runs (the simulated
joint exercises its contact path without moving), the flight log's writer
thread runs and pyarrow is loaded, the I/O watchdog thread starts, and the
cyclic garbage collector is run once and then held off (the loop creates no
reference cycles; a collection pause is jitter).

**Deadline policy** (that of ros2_control's controller manager and ROS 2
timers): a cycle that overruns, so that whole periods have elapsed when it
ends, is never caught up by firing the missed cycles back to back.  The loop
skips the periods that have wholly elapsed, counts them (the log's ``missed``
column, :meth:`LoopReport.timing`), and runs the slot whose period is under way
at once; the controller's step sees that slot's loop time.  A cycle less than a
period late (a slow wake-up, a short preemption) is not a miss: it runs at
once and its lateness is logged (``late``), so every slot gets at most one
command and commands stay on the slot grid.  More than ``SafetyLimits.missed_deadlines`` consecutive missed
periods make a protective stop.  A backend call that blocks is watched by a
thread that commands zero torque after ``SafetyLimits.io_timeout``.

Any stop (a latched fault, Ctrl-C, an exception of the backend, the controller
or the log, the end of the run) is safe: the loop itself writes zero torque
(guarded), then calls ``backend.stop()`` once, and records the fault with its
reason.  With ``clock="simulated"`` the loop does not wait (a simulated backend
runs as fast as it can and the run is reproducible); with ``clock="realtime"``
it keeps the wall-clock schedule.  The report keeps at most ``keep_rows`` rows
in memory (the latest ones); the log is the record of long runs.

References
----------
Henriksson 2000, ch. 6-7 (the 200 Hz implementation the controllers come
from); Franka Robotics, libfranka's real-time loop and its stop on
communication errors; ros2_control, ``controller_manager`` ``ros2_control_node``
(overrun detection: skip to the next period, count the missed cycles).
"""

from __future__ import annotations

import copy
import gc
import math
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np

from .. import __version__
from .._core.errors import ParameterError
from ..control import Command, SignalLayout, put_joint, put_time, put_true_state, put_wrench
from ..signals import Constant, Signal, as_signal
from ..simulation import sample_count
from ._backend import RobotBackend
from ._log import FlightRecorder
from ._parameters import prepare as prepare_parameters
from ._safety import FAULT_CODES, Fault, SafetyLimits, Supervisor

__all__ = ["run_loop", "LoopReport", "LOG_COLUMNS", "LOG_UNITS", "Clock", "KEEP_ROWS", "log_columns"]

#: 'locked': a robot locked to the controller's packets (a network backend with clock='locked'):
#: the loop does not wait, as with 'simulated'; the backend's read waits for the robot's answer.
Clock = Literal["realtime", "simulated", "locked"]
#: Columns of the flight log, one row per cycle.
LOG_COLUMNS = (("cycle", "int64"), ("t", "float64"), ("position", "float64"),
               ("force", "float64"), ("reference", "float64"), ("command", "float64"),
               ("torque", "float64"), ("late", "float64"), ("missed", "int64"),
               ("dropout", "int8"), ("fault", "int8"))
#: Units of the log's columns (the reference's is the controller's ``reference_unit``).
LOG_UNITS = {"cycle": "", "t": "s", "position": "rad", "force": "N", "reference": "rad",
             "command": "Nm", "torque": "Nm", "late": "s", "missed": "", "dropout": "", "fault": ""}
#: The per-joint channels of the log, in column order.
JOINT_CHANNELS = ("position", "force", "reference", "command", "torque")
_NO_STATE = (math.nan,) * 4


#: The wrench columns of the log (a backend with a six-axis wrench), after all the others.
WRENCH_COLUMNS = tuple((f"wrench.{c}", "float64") for c in ("Fx", "Fy", "Fz", "Tx", "Ty", "Tz"))


def log_columns(n_joints: int = 1, wrench: bool = False) -> tuple[tuple[str, str], ...]:
    """The flight log's columns for ``n_joints`` joints: :data:`LOG_COLUMNS` for one joint,
    and for several each per-joint channel once per joint (``position[0]``, ``position[1]``, ...);
    with ``wrench`` the six measured wrench components (``wrench.Fx`` ... ``wrench.Tz``) last."""
    extra = WRENCH_COLUMNS if wrench else ()
    if n_joints == 1:
        return LOG_COLUMNS + extra
    joints = tuple((f"{name}[{j}]", "float64") for name in JOINT_CHANNELS for j in range(n_joints))
    return LOG_COLUMNS[:2] + joints + LOG_COLUMNS[7:] + extra


def _log_units(n_joints: int, reference_unit, wrench: bool = False) -> dict[str, str]:
    units = dict(LOG_UNITS)
    if wrench:
        units.update((name, "N" if name[-2] == "F" else "Nm") for name, _ in WRENCH_COLUMNS)
    if isinstance(reference_unit, str):
        reference_unit = (reference_unit,) * n_joints
    if len(reference_unit) != n_joints:
        raise ParameterError(f"controller.reference_unit = {reference_unit!r}: expected one unit "
                             f"or {n_joints}, one per joint")
    if n_joints == 1:
        return dict(units, reference=str(reference_unit[0]))
    for name in JOINT_CHANNELS:
        unit = units.pop(name)
        for j in range(n_joints):
            units[f"{name}[{j}]"] = str(reference_unit[j]) if name == "reference" else unit
    return units


#: Rows a LoopReport keeps in memory by default (the latest; about 88 MB).
KEEP_ROWS = 1_000_000
_SPIN = 2e-4          # at most the last 0.2 ms before a deadline are spent spinning, not sleeping
_WATCH_MIN = 1e-4     # the I/O watchdog's shortest wait (s)
_MARGIN_STEP = 2e-6  # the waker's quantile step (s), the same up and down: the median
_WARMUP_STEPS = 3     # controller steps on a throw-away state before the clock starts
_PHASE_KIND = {"read": "backend error", "write": "backend error", "step": "controller error",
               "reference": "controller error", "warm-up": "controller error", "log": "log error"}


@dataclass(frozen=True, eq=False)
class LoopReport:
    """What a run of the loop did.

    Attributes
    ----------
    status : {'completed', 'protective stop'}
    fault : Fault or None
        Why the loop stopped early.
    Ts : float
        Period (s).
    cycles : int
        Cycles run (commands of the controller written).
    t, position, force, reference, command, torque, late : ndarray
        Per logged row (the last is the final measurement, or the cycle of the
        fault; with several joints ``position`` ... ``torque`` have one column
        per joint): loop time (s), measured position (rad), measured force (N),
        reference, the controller's command (Nm; on the last row, where the
        controller is not stepped, the zero the loop commands when it stops;
        a non-finite command the controller returned is kept as it was), the
        torque applied after the supervisor (Nm), and how late the cycle
        started (s; 0 with the simulated clock).
    missed : ndarray of int
        Periods skipped just before each row after an overrun.
    dropout : ndarray of int
        The row's measurement: 0 fresh, 1 stale, 2 non-finite
        (:data:`~forcekit.runtime.DROPOUT_CODES`).
    clock : {'realtime', 'simulated', 'locked'}
    log : Path or None
        The flight log written, if any.
    wall_seconds : float
        Wall time of the loop.
    counts : dict
        What the watchdogs tolerated over the whole run: ``stale`` and
        ``non_finite`` readings, ``missed`` periods, ``overruns``, ``dropouts``
        (streaks of bad readings, one event each in the log).
    first_row : int
        The cycle number of row 0 (> 0 when the run had more than ``keep_rows``
        rows and only the latest were kept).
    n_joints : int
        Number of joints of the backend.
    wrench : ndarray (rows, 6)
        The raw measured wrench per row (N, N m) as the law received it (a held
        reading over a dropout), with a backend whose layout has one; (rows, 0)
        otherwise.
    """

    status: str
    fault: Fault | None
    Ts: float
    cycles: int
    t: np.ndarray
    position: np.ndarray
    force: np.ndarray
    reference: np.ndarray
    command: np.ndarray
    torque: np.ndarray
    late: np.ndarray
    clock: str
    log: Path | None = None
    wall_seconds: float = 0.0
    meta: dict = field(default_factory=dict)
    missed: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    dropout: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int8))
    counts: dict = field(default_factory=dict)
    first_row: int = 0
    max_late: float = 0.0
    n_joints: int = 1
    wrench: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))

    @property
    def completed(self) -> bool:
        return self.status == "completed"

    def timing(self) -> dict[str, float]:
        """Lateness of the cycles' starts (s): median and 99th percentile (over the rows
        kept), maximum; and ``missed``, the periods skipped after overruns (whole run)."""
        late = self.late[: max(0, self.cycles - self.first_row)]
        missed = int(self.counts.get("missed", int(np.sum(self.missed))))
        if late.size == 0:
            return {"median": 0.0, "p99": 0.0, "max": 0.0, "missed": missed}
        return {"median": float(np.median(late)), "p99": float(np.percentile(late, 99)),
                "max": max(float(late.max()), self.max_late), "missed": missed}

    def to_dict(self) -> dict[str, Any]:
        """JSON-friendly summary (no per-cycle arrays)."""
        return {"status": self.status, "fault": None if self.fault is None else self.fault.to_dict(),
                "Ts": self.Ts, "cycles": self.cycles, "clock": self.clock,
                "timing": self.timing(), "counts": dict(self.counts),
                "wall_seconds": self.wall_seconds,
                "log": None if self.log is None else str(self.log), "meta": self.meta}


class _Waker:
    """Sleep until a little before each deadline, then spin the rest; returns the time reached.

    How early it wakes is ``margin``: an estimate of how late the operating
    system ends a sleep (timer slack, scheduling latency), tracked as the
    median of the recent wake-up delays by a stochastic quantile step (up
    :data:`_MARGIN_STEP` when a wake-up came after the deadline, down as much
    otherwise), kept within ``[0, _SPIN]``.  Half the cycles then start a few
    microseconds late, the others spin a few microseconds: the spin is a
    fraction of the wake-up delay's spread, not a fixed 0.2 ms a period, so the
    loop keeps its schedule at little more CPU than a plain sleep-to-deadline
    loop's.
    """

    __slots__ = ("margin", "_clock", "_sleep")

    def __init__(self, clock: Callable[[], float] = time.perf_counter,
                 sleep: Callable[[float], Any] = time.sleep, margin: float = _SPIN / 2) -> None:
        self.margin = margin
        self._clock, self._sleep = clock, sleep

    def __call__(self, deadline: float) -> float:
        clock = self._clock
        now = clock()
        margin = self.margin
        wake = deadline - margin
        if wake > now:
            self._sleep(wake - now)
            now = clock()
            # a wake-up after the deadline: wake a little earlier next time; else later
            margin = margin + _MARGIN_STEP if now > deadline else margin - _MARGIN_STEP
            self.margin = min(max(margin, 0.0), _SPIN)
        while now < deadline:
            now = clock()
        return now


def _check(controller, backend, duration, clock, keep_rows) -> tuple[float, int]:
    """(Ts, cycles), or a ParameterError naming the bad argument."""
    for name in ("Ts", "initial_state", "step"):
        if not hasattr(controller, name):
            raise ParameterError(f"controller = {controller!r}: expected a controller with Ts, "
                                 "initial_state and step (e.g. forcekit.control.ImpedanceController)")
    if not isinstance(backend, RobotBackend):
        raise ParameterError(f"backend = {backend!r}: expected a RobotBackend "
                             "(e.g. forcekit.runtime.SimulatedJoint)")
    if clock not in ("realtime", "simulated", "locked"):
        raise ParameterError(f"clock = {clock!r}: expected 'realtime', 'simulated' or 'locked'")
    if clock == "locked" and getattr(backend, "clock", None) != "locked":
        raise ParameterError(f"clock = 'locked' with backend {type(backend).__name__}: expected a "
                             "network backend locked to the loop's packets (e.g. "
                             "forcekit.runtime.UdpBackend(url, clock='locked')); an in-process "
                             "joint runs with clock='simulated'")
    if isinstance(keep_rows, bool) or not isinstance(keep_rows, int) or keep_rows < 2:
        raise ParameterError(f"keep_rows = {keep_rows!r}: expected a whole number of rows >= 2")
    if getattr(controller, "uses_true_state", False) and not backend.provides_true_state:
        raise ParameterError("the controller reads the true state (velocity='true'), which this "
                             "backend does not provide: expected velocity='derivative' or an "
                             "observer-based law")
    n_backend = backend.n_joints
    if isinstance(n_backend, bool) or not isinstance(n_backend, int) or n_backend < 1:
        raise ParameterError(f"backend.n_joints = {n_backend!r}: expected an integer >= 1")
    layout = backend.layout
    if not isinstance(layout, SignalLayout) or layout.n_joints != n_backend:
        raise ParameterError(f"backend.layout = {layout!r}: expected a SignalLayout of "
                             f"backend.n_joints = {n_backend} joint(s)")
    n_law = getattr(controller, "n_joints", 1)
    if n_law != n_backend:
        raise ParameterError(f"the controller drives {n_law} joint(s) and the backend has "
                             f"{n_backend}: expected the same number (e.g. "
                             "forcekit.control.Independent([...]) of one law per joint)")
    Ts = float(controller.Ts)
    return Ts, sample_count(duration, Ts)          # SamplingError for a bad duration


class _IoWatchdog:
    """A thread that stops the robot when a backend call blocks longer than ``timeout``.

    The loop arms it (:meth:`arm`) before each ``read``/``write`` and disarms it
    after; two attribute stores, no lock.  If a call stays armed too long the
    thread commands zero torque, calls ``backend.stop()`` and latches the fault
    (the loop, once the call returns, ends without stopping again).
    """

    def __init__(self, backend, supervisor, timeout: float, recorder, zero) -> None:
        self._backend, self._supervisor, self._recorder = backend, supervisor, recorder
        self._zero = zero
        self.timeout = timeout
        self._since: float | None = None
        self._what, self._cycle, self._t = "read", 0, 0.0
        self.fired = False
        self._done = threading.Event()
        self._thread = threading.Thread(target=self._watch, name="forcekit-io-watchdog", daemon=True)
        self._thread.start()

    def arm(self, what: str, cycle: int, t: float) -> None:
        self._what, self._cycle, self._t = what, cycle, t
        self._since = time.perf_counter()

    def disarm(self) -> None:
        self._since = None

    def _watch(self) -> None:
        # no fixed poll (200 wake-ups a second at the default 20 ms were 0.5 % of a core): the
        # thread wakes when the call armed last would have blocked too long (a call armed
        # later cannot expire sooner), or a timeout from now when none is armed
        wait = self.timeout
        while not self._done.wait(wait):
            since = self._since
            now = time.perf_counter()
            if since is None or now - since <= self.timeout:
                wait = max((now if since is None else since) + self.timeout - now, _WATCH_MIN)
                continue
            self.fired = True
            what, cycle, t = self._what, self._cycle, self._t
            self._supervisor.stop(f"{what} blocked", cycle, t,
                                  f"backend.{what}() blocked for more than {self.timeout * 1e3:.3g} ms "
                                  "(io_timeout): zero torque commanded and the robot stopped by the "
                                  "watchdog while the call hung")
            errors = _safe_stop(self._backend, already=False, zero=self._zero)
            actions = {name: errors.get(name, "done") for name in ("zero torque", "stop")}
            if self._recorder is not None:
                try:
                    self._recorder.event("watchdog", what=f"{what} blocked", cycle=cycle, t=t,
                                         timeout=self.timeout, actions=actions)
                except Exception:                 # noqa: BLE001 - the loop records the fault too
                    pass
            return

    def close(self) -> None:
        self._done.set()
        self._thread.join()


def _warm_up(controller, backend, layout, refs, progress) -> None:
    """Pay the first-call costs before the clock starts, moving nothing.

    The controller is stepped on a throw-away state (its kernels load); the
    real state is made at the first cycle from the first real measurement.
    """
    n = layout.n_joints
    r0 = [float(ref.value(0.0)) for ref in refs]
    m = np.full(layout.size, np.nan)
    put_time(m, 0.0)
    for j in range(n):
        put_joint(m, n, j, 0.0, 0.0, r0[j])
    if layout.wrench:                   # a law that reads the wrench is warmed on a finite one
        put_wrench(m, n, (0.0,) * 6)
    q0, r0 = (0.0, r0[0]) if n == 1 else (np.zeros(n), np.array(r0))
    scratch = copy.deepcopy(controller.initial_state(q0, r0))   # never the run's state
    for _ in range(_WARMUP_STEPS):
        controller.step(scratch, m.copy())
    backend.warm_up()
    if progress is not None:
        progress(0)


def run_loop(controller, backend: RobotBackend, *, duration: float, reference=0.0,
             limits: SafetyLimits | None = None, log: str | Path | None = None,
             clock: Clock = "realtime", meta: dict | None = None,
             progress: Callable[[int], Any] | None = None, keep_rows: int = KEEP_ROWS,
             parameters=None) -> LoopReport:
    """Run ``controller`` against ``backend`` at its period for ``duration`` seconds.

    Parameters
    ----------
    controller : Controller
        Any controller with ``Ts``, ``initial_state`` and ``step`` (the object
        :func:`~forcekit.simulation.simulate` takes).
    backend : RobotBackend
        The robot, e.g. :class:`SimulatedJoint`.
    duration : float
        Run time (s): ``ceil(duration / Ts)`` periods, then the final measurement.
    reference : float or Signal, or a sequence of them
        The controller's reference (rad or N) as a function of loop time; with
        several joints, one per joint (a single one is every joint's).
    limits : SafetyLimits, optional
        What the supervisor enforces (default: the watchdogs only).
    log : path, optional
        A new flight log (Arrow IPC stream, see :mod:`._log`): one row per
        cycle (:data:`LOG_COLUMNS`, units in its meta), events in
        ``<log>.events.jsonl`` (start, dropouts, watchdog, fault, close).
    clock : {'realtime', 'simulated', 'locked'}
        Keep the wall-clock schedule, or step as fast as possible ('locked': as
        fast as a network robot locked to the loop's packets answers).
    meta : dict, optional
        Stored in the log and the report.
    progress : callable, optional
        Called with the number of cycles done since the last call (about every
        0.1 s of loop time).
    keep_rows : int
        Rows the report keeps in memory (the latest); the log keeps them all.
    parameters : Schedule or ParameterChannel, or a list of them, optional
        Run-time changes of the law's gains and the reference level, applied at
        cycle boundaries and ramped (:mod:`._parameters`); checked before the
        backend starts, each change an event in the log.

    Returns
    -------
    LoopReport

    Notes
    -----
    The deadline policy (see the module docstring): an overrun never leads to
    a burst of catch-up cycles; the loop skips the periods that have wholly
    elapsed and counts them (a cycle less than a period late runs at once).  Every stop commands zero torque, then calls
    ``backend.stop()``; exceptions of the backend, the controller and the log
    make a protective stop with the exception in the fault's message (faults
    "backend error", "controller error", "log error"), as does Ctrl-C; a backend's
    exception that names its fault kind (a ``fault_kind`` attribute, one of
    :data:`~forcekit.runtime.FAULT_CODES`: the UDP link's "robot lost" and "robot
    stopped") makes a fault of that kind.
    """
    Ts, n = _check(controller, backend, duration, clock, keep_rows)
    limits = SafetyLimits() if limits is None else limits
    layout = backend.layout
    nj = layout.n_joints
    one = nj == 1
    supervisor = Supervisor(limits, Ts, nj)
    refs = _references(reference, nj)
    # constant references (the task-space laws' 0.0, a set point) read once, not every cycle
    levels = (None if not all(isinstance(s, Constant) for s in refs)
              else float(refs[0].level) if one else [float(s.level) for s in refs])
    tuner = prepare_parameters(parameters, controller, duration=duration, Ts=Ts, limits=limits,
                               references=refs, n_joints=nj)
    meta = dict(meta or {})
    has_wrench = layout.wrench
    units = _log_units(nj, getattr(controller, "reference_unit", "rad"), has_wrench)
    columns = log_columns(nj, has_wrench)
    meta.update(forcekit=__version__, Ts=Ts, cycles=n, clock=clock, limits=limits.to_dict(),
                controller=type(controller).__name__, units=units,
                deadline_policy="skip to the next period boundary; missed periods counted")
    if tuner is not None:
        meta.update(parameters=tuner.describe())
    if not one:
        meta.update(n_joints=nj)
    size = min(n + 1, keep_rows)
    rows = np.full((size, len(columns)), np.nan)
    recorder = FlightRecorder(log, columns, meta=meta) if log is not None else None
    m = np.full(layout.size, np.nan)
    P, F = layout.position, layout.force
    W = m[layout.wrench_slice] if has_wrench else None     # a view: what read() filled
    zero = 0.0 if one else np.zeros(nj)
    truth = backend.provides_true_state
    every = max(1, round(0.1 / Ts))
    try:
        backend.start(Ts, n)
    except BaseException as exc:
        if recorder is not None:       # no run: leave a closed log that says why
            recorder.event("error", error=repr(exc))
            recorder.close(status="error", cycles=0, wall_seconds=0.0)
        raise
    k = slot = written = reported = 0
    state, status, error, phase = None, "completed", None, "warm-up"
    dropout_from, dropout_t, dropout_kinds, dropouts = -1, 0.0, set(), 0
    max_late, log_error, watchdog = 0.0, None, None
    row_done = False
    gc_was_on = gc.isenabled()
    realtime = clock == "realtime"
    wait = _Waker()
    t0 = wall0 = time.perf_counter()
    try:
        _warm_up(controller, backend, layout, refs, progress)
        if realtime:
            watchdog = _IoWatchdog(backend, supervisor, limits.io_timeout_for(Ts), recorder, zero)
        if recorder is not None:
            recorder.event("start", cycles=n, Ts=Ts, clock=clock)
        # the loop makes no reference cycles: the cyclic collector's pauses are pure jitter
        if realtime:
            gc.collect()
            gc.disable()
        # the first slot one period ahead, so that it is not already past
        t0 = wall0 = time.perf_counter() + (Ts if realtime else 0.0)
        while True:
            row_done = False
            missed = 0
            late = 0.0
            if realtime:
                while True:
                    deadline = t0 + slot * Ts
                    now = time.perf_counter()
                    if now - deadline >= Ts and slot < n:
                        # overrun: the periods that have wholly elapsed are skipped and
                        # counted, never fired back to back; a cycle less than a period
                        # late runs at once (its lateness is logged, it is not a miss)
                        skip = min(math.floor((now - deadline) / Ts), n - slot)
                        slot += skip
                        missed += skip
                        continue
                    late = wait(deadline) - deadline
                    if late < Ts or slot >= n:
                        break
                max_late = max(max_late, late)
                supervisor.deadline(k, slot * Ts, missed)
            t = slot * Ts
            phase = "read"
            if watchdog is not None:
                watchdog.arm("read", k, t)
            fresh = backend.read(m)
            if watchdog is not None:
                watchdog.disarm()
            # the raw wrench is checked here, before the law: a force limit broken by this
            # reading stops the robot in this very cycle (no step, zero torque)
            if one:
                q, f = supervisor.measurement(k, t, float(m[1]), float(m[2]), bool(fresh), W)
            else:
                q, f = supervisor.measurement(k, t, m[P].tolist(), m[F].tolist(), bool(fresh), W)
            code = supervisor.dropout
            if code and dropout_from < 0:
                dropout_from, dropout_t = k, t
            if code:
                dropout_kinds.add(code)
            elif dropout_from >= 0:     # a dropout streak ended: one event for it
                dropouts += 1
                if recorder is not None:
                    phase = "log"
                    recorder.event("dropout", wait=False,
                                   **_dropout_fields(dropout_from, dropout_t, k, dropout_kinds))
                dropout_from, dropout_kinds = -1, set()
            phase = "reference"
            if levels is not None:      # constant references: the same numbers every cycle
                r = levels if one else list(levels)
            else:
                r = float(refs[0].value(t)) if one else [float(s.value(t)) for s in refs]
            if tuner is not None:       # run-time parameters: changes start between two steps
                controller, r = tuner.boundary(k, t, r, recorder)
            u = math.nan
            torque = zero
            final = slot >= n
            stepped = False
            if not final and supervisor.fault is None:
                # the one builder: time, then each joint's channels
                put_time(m, t)
                if one:
                    put_joint(m, 1, 0, q, f, r)
                    if not truth:
                        put_true_state(m, 1, 0, _NO_STATE, False)
                else:
                    for j in range(nj):
                        put_joint(m, nj, j, q[j], f[j], r[j])
                        if not truth:
                            put_true_state(m, nj, j, _NO_STATE, False)
                phase = "step"
                if state is None:
                    state = (controller.initial_state(q, r) if one
                             else controller.initial_state(np.array(q), np.array(r)))
                u = controller.step(state, m)
                if isinstance(u, Command):
                    u = u.torque
                u = float(u) if one else Command.torques(u, nj)
                stepped = True
                torque = supervisor.command(k, t, u)
                supervisor.plausibility(k, t, q, f, torque)
            fault = supervisor.fault
            if not final and fault is None:
                phase = "write"
                if watchdog is not None:
                    watchdog.arm("write", k, t)
                backend.write(torque)
                if watchdog is not None:
                    watchdog.disarm()
                written += 1
            elif not stepped:
                u = zero                # not asked: the zero the loop commands on stopping
            if one:
                row = (k, t, q, f, r, u, torque, late, missed, code, 0 if fault is None else fault.code)
            else:
                row = (k, t, *q, *f, *r, *u, *torque, late, missed, code,
                       0 if fault is None else fault.code)
            if W is not None:
                row = (*row, *W.tolist())
            rows[k % size] = row
            row_done = True
            if recorder is not None:
                phase = "log"
                recorder.append_row(row)    # the loop's own numbers: no per-row checks
            if progress is not None and written - reported >= every:
                progress(written - reported)
                reported = written
            if final or fault is not None:
                break
            k += 1
            slot += 1
    except KeyboardInterrupt:
        supervisor.stop("interrupted", k, slot * Ts, "interrupted by the user (Ctrl-C)")
    except Exception as exc:
        kind = _PHASE_KIND.get(phase, "backend error")
        if phase in ("read", "write") and getattr(exc, "fault_kind", None) in FAULT_CODES.values():
            kind = exc.fault_kind       # the backend names what failed (e.g. "robot lost")
        where = {"read": "backend.read()", "write": "backend.write()", "step": "controller.step()",
                 "reference": "the reference", "warm-up": "the warm-up (before the clock)",
                 "log": "the flight log"}.get(phase, phase)
        supervisor.stop(kind, k, slot * Ts, f"{type(exc).__name__} in {where}: {exc}")
        if kind == "log error":
            log_error = exc
    except BaseException as exc:
        status, error = "error", exc
        raise
    finally:
        if watchdog is not None:
            watchdog.close()
        if tuner is not None:
            tuner.close()
        if gc_was_on:
            gc.enable()
        stop_errors = _safe_stop(backend, already=watchdog is not None and watchdog.fired, zero=zero)
        wall = time.perf_counter() - wall0
        if recorder is not None and log_error is None:
            try:                        # every row on disk now, so a failure is a fault event too
                recorder.flush()
            except OSError as exc:
                log_error = exc
                supervisor.stop("log error", k, slot * Ts,
                                f"{type(exc).__name__} in the flight log: {exc}")
        fault = supervisor.fault
        if fault is not None and error is None:
            status = "protective stop"
        pending = []
        if dropout_from >= 0:           # a dropout still going on at the stop
            dropouts += 1
            pending.append(_dropout_fields(dropout_from, dropout_t, k + 1, dropout_kinds))
        counts = dict(supervisor.counts, dropouts=dropouts)
        if recorder is not None:
            late_error = _close_log(recorder, fault, error, stop_errors, status, written, wall,
                                    counts, pending)
            if late_error is not None and fault is None:
                # the run ended but its record did not reach the disk: an I/O fault all the same
                supervisor.stop("log error", k, slot * Ts,
                                f"{type(late_error).__name__} in the flight log: {late_error}")
                fault, status = supervisor.fault, "protective stop"
    if progress is not None and written > reported:
        progress(written - reported)
    last = k if row_done else k - 1        # an interrupted cycle has no row
    count = last + 1
    first = max(0, count - size)
    order = np.arange(first, count) % size
    kept = rows[order]
    meta = dict(meta, stop_errors=stop_errors) if stop_errors else meta
    # the per-joint channels: one column each with one joint, (rows, n) blocks with several
    joint = {name: (kept[:, 2 + i].copy() if one else kept[:, 2 + i * nj: 2 + (i + 1) * nj].copy())
             for i, name in enumerate(JOINT_CHANNELS)}
    tail = 2 + 5 * nj
    return LoopReport(status=status, fault=fault, Ts=Ts, cycles=written, t=kept[:, 1].copy(),
                      **joint, late=kept[:, tail].copy(), clock=clock,
                      log=None if log is None else Path(log), wall_seconds=wall, meta=meta,
                      missed=kept[:, tail + 1].astype(np.int64),
                      dropout=kept[:, tail + 2].astype(np.int8),
                      counts=counts, first_row=first, max_late=max_late, n_joints=nj,
                      wrench=kept[:, tail + 4: tail + 10].copy() if has_wrench
                      else np.zeros((kept.shape[0], 0)))


def _references(reference, n_joints: int) -> list:
    """One Signal per joint: a sequence of ``n_joints`` numbers or signals, or one for all."""
    if (n_joints > 1 and isinstance(reference, list | tuple) and len(reference) == n_joints
            and all(isinstance(x, Signal | int | float | np.number) or callable(x) for x in reference)):
        return [as_signal(f"reference[{j}]", x) for j, x in enumerate(reference)]
    return [as_signal("reference", reference)] * n_joints


def _safe_stop(backend, already: bool, zero=0.0) -> dict[str, str]:
    """Zero torque (to every joint), then ``stop()``, each guarded; what failed (call -> error)."""
    if already:                      # the I/O watchdog did both while a call hung
        return {}
    errors = {}
    calls = (("zero torque", lambda: backend.write(zero)), ("stop", backend.stop))
    if getattr(backend, "command_mode", "torque") != "torque":
        calls = calls[1:]            # a zero reference would move the robot: its stop() lets go
    for name, call in calls:
        try:
            call()
        except Exception as exc:     # noqa: BLE001 - the robot must still be told to stop
            errors[name] = f"{type(exc).__name__}: {exc}"
    return errors


def _dropout_fields(first: int, t: float, end: int, kinds: set) -> dict:
    return {"cycle": first, "t": t, "cycles": end - first,
            "kinds": sorted("stale" if c == 1 else "non-finite" for c in kinds)}


def _close_log(recorder, fault, error, stop_errors, status, written, wall, counts,
               pending) -> OSError | None:
    """The closing events and the end of the stream; a failing log does not hide the run's end.

    Returns the I/O error that closing the log met (None if it closed cleanly).
    """
    def event(kind, **fields):
        try:
            recorder.event(kind, **fields)
        except Exception:            # noqa: BLE001 - e.g. the disk is full: the report says why
            pass

    for fields in pending:
        event("dropout", **fields)
    if fault is not None:
        event("fault", fault=fault.to_dict())
    if stop_errors:
        event("stop error", errors=stop_errors)
    if error is not None:
        event("error", error=repr(error))
    try:
        recorder.close(status=status, cycles=written, wall_seconds=wall, counts=counts)
    except OSError as exc:
        return exc
    return None
