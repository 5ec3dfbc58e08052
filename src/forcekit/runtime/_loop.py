"""The fixed-rate loop: the simulator's controller object stepped against a robot backend.

Each cycle k (loop time ``t = k Ts``)::

    wait for the deadline t0 + k Ts        (realtime clock: sleep, then spin)
    fresh = backend.read(m)                 measured position and force
    supervisor checks the measurement       limits, stale-measurement watchdog
    u = controller.step(state, m)           the very same step() the simulator calls
    torque = supervisor.command(u)          saturation, slew-rate limit
    backend.write(torque); log the cycle

A latched fault (or Ctrl-C, or an error in the backend) ends the loop with a
protective stop: zero torque, ``backend.stop()``, the fault in the log.  With
``clock="simulated"`` the loop does not wait (a simulated backend runs as fast
as it can and the run is reproducible); with ``clock="realtime"`` it keeps the
wall-clock schedule, measures how late each cycle started, and holds Python's
cyclic garbage collector off (the loop creates no reference cycles; a
collection pause is jitter).  The report keeps every row in memory (72 bytes
a cycle: 260 MB an hour at 1 kHz); the log is the record of long runs.

References
----------
Henriksson 2000, ch. 6-7 (the 200 Hz implementation the controllers come
from); Franka Robotics, libfranka's real-time loop and its stop on
communication errors.
"""

from __future__ import annotations

import gc
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np

from .. import __version__
from .._errors import ForcekitError, ParameterError
from ..design._measurement import M_F, M_Q, M_R, M_SIZE, M_T, M_X
from ..signals import as_signal
from ..simulation._plan import sample_count
from ._backend import RobotBackend
from ._log import FlightRecorder
from ._safety import Fault, SafetyLimits, Supervisor

__all__ = ["run_loop", "LoopReport", "LOG_COLUMNS", "Clock"]

Clock = Literal["realtime", "simulated"]
#: Columns of the flight log, one row per cycle.
LOG_COLUMNS = (("cycle", "int64"), ("t", "float64"), ("position", "float64"),
               ("force", "float64"), ("reference", "float64"), ("command", "float64"),
               ("torque", "float64"), ("late", "float64"), ("fault", "int8"))
_SPIN = 2e-4          # the last 0.2 ms before a deadline are spent spinning, not sleeping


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
        Cycles run (commands written).
    t, position, force, reference, command, torque, late : ndarray
        Per logged row (cycles + 1 rows: the last is the final measurement,
        with command nan and torque 0): loop time (s), measured position
        (rad), measured force (N), reference, the controller's command (Nm),
        the torque applied after the supervisor (Nm), and how late the cycle
        started (s; 0 with the simulated clock).
    clock : {'realtime', 'simulated'}
    log : Path or None
        The flight log written, if any.
    wall_seconds : float
        Wall time of the loop.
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

    @property
    def completed(self) -> bool:
        return self.status == "completed"

    def timing(self) -> dict[str, float]:
        """Lateness of the cycles' starts: median, 99th percentile and maximum (s), misses."""
        late = self.late[: self.cycles]
        if late.size == 0:
            return {"median": 0.0, "p99": 0.0, "max": 0.0, "missed": 0}
        return {"median": float(np.median(late)), "p99": float(np.percentile(late, 99)),
                "max": float(late.max()), "missed": int(np.sum(late > self.Ts))}

    def to_dict(self) -> dict[str, Any]:
        """JSON-friendly summary (no per-cycle arrays)."""
        return {"status": self.status, "fault": None if self.fault is None else self.fault.to_dict(),
                "Ts": self.Ts, "cycles": self.cycles, "clock": self.clock,
                "timing": self.timing(), "wall_seconds": self.wall_seconds,
                "log": None if self.log is None else str(self.log), "meta": self.meta}


def _wait_until(deadline: float) -> float:
    """Sleep, then spin, until ``perf_counter() >= deadline``; returns the time reached."""
    now = time.perf_counter()
    if deadline - now > _SPIN:
        time.sleep(deadline - now - _SPIN)
    while (now := time.perf_counter()) < deadline:
        pass
    return now


def _check(controller, backend, duration, clock) -> tuple[float, int]:
    """(Ts, cycles), or a ParameterError naming the bad argument."""
    for name in ("Ts", "initial_state", "step"):
        if not hasattr(controller, name):
            raise ParameterError(f"controller = {controller!r}: expected a controller with Ts, "
                                 "initial_state and step (e.g. forcekit.design.ImpedanceController)")
    if not isinstance(backend, RobotBackend):
        raise ParameterError(f"backend = {backend!r}: expected a RobotBackend "
                             "(e.g. forcekit.runtime.SimulatedJoint)")
    if clock not in ("realtime", "simulated"):
        raise ParameterError(f"clock = {clock!r}: expected 'realtime' or 'simulated'")
    if getattr(controller, "uses_true_state", False) and not backend.provides_true_state:
        raise ParameterError("the controller reads the true state (velocity='true'), which this "
                             "backend does not provide: expected velocity='derivative' or an "
                             "observer-based law")
    Ts = float(controller.Ts)
    return Ts, sample_count(duration, Ts)          # SamplingError for a bad duration


def run_loop(controller, backend: RobotBackend, *, duration: float, reference=0.0,
             limits: SafetyLimits | None = None, log: str | Path | None = None,
             clock: Clock = "realtime", meta: dict | None = None,
             progress: Callable[[int], Any] | None = None) -> LoopReport:
    """Run ``controller`` against ``backend`` at its period for ``duration`` seconds.

    Parameters
    ----------
    controller : Controller
        Any controller with ``Ts``, ``initial_state`` and ``step`` (the object
        :func:`~forcekit.simulation.simulate` takes).
    backend : RobotBackend
        The robot, e.g. :class:`SimulatedJoint`.
    duration : float
        Run time (s); ``ceil(duration / Ts)`` cycles.
    reference : float or Signal
        The controller's reference (rad or N) as a function of loop time.
    limits : SafetyLimits, optional
        What the supervisor enforces (default: the stale-measurement and
        deadline watchdogs only).
    log : path, optional
        A new flight log (Arrow IPC stream, see :mod:`._log`): one row per
        cycle (:data:`LOG_COLUMNS`), events in ``<log>.events.jsonl``.
    clock : {'realtime', 'simulated'}
        Keep the wall-clock schedule, or step as fast as possible.
    meta : dict, optional
        Stored in the log and the report.
    progress : callable, optional
        Called with the number of cycles done since the last call (about every
        0.1 s of loop time).

    Returns
    -------
    LoopReport
    """
    Ts, n = _check(controller, backend, duration, clock)
    limits = SafetyLimits() if limits is None else limits
    supervisor = Supervisor(limits, Ts)
    ref = as_signal("reference", reference)
    meta = dict(meta or {})
    meta.update(forcekit=__version__, Ts=Ts, cycles=n, clock=clock, limits=limits.to_dict(),
                controller=type(controller).__name__)
    rows = np.full((n + 1, len(LOG_COLUMNS)), np.nan)
    recorder = FlightRecorder(log, LOG_COLUMNS, meta=meta) if log is not None else None
    m = np.full(M_SIZE, np.nan)
    every = max(1, round(0.1 / Ts))
    try:
        backend.start(Ts, n)
    except BaseException as exc:
        if recorder is not None:       # no run: leave a closed log that says why
            recorder.event("error", error=repr(exc))
            recorder.close(status="error", cycles=0, wall_seconds=0.0)
        raise
    k = written = reported = 0
    state, status, error = None, "completed", None
    if recorder is not None:
        recorder.event("start", cycles=n, Ts=Ts, clock=clock)
    # the loop makes no reference cycles: the cyclic collector's pauses are pure jitter
    gc_was_on = gc.isenabled()
    if clock == "realtime":
        gc.collect()
        gc.disable()
    t0 = time.perf_counter()
    try:
        while True:
            t = k * Ts
            late = 0.0
            if clock == "realtime":
                late = _wait_until(t0 + t) - (t0 + t)
                supervisor.deadline(k, t, late)
            fresh = backend.read(m)
            q, f = supervisor.measurement(k, t, float(m[M_Q]), float(m[M_F]), bool(fresh))
            r = float(ref.value(t))
            u = math.nan
            torque = 0.0
            if k < n and supervisor.fault is None:
                m[M_T], m[M_Q], m[M_F], m[M_R] = t, q, f, r
                if not backend.provides_true_state:
                    m[M_X:M_X + 4] = math.nan
                if state is None:
                    state = controller.initial_state(q, r)
                u = float(controller.step(state, m))
                torque = supervisor.command(k, t, u)
            fault = supervisor.fault
            if k < n and fault is None:
                backend.write(torque)
                written += 1
            rows[k] = (k, t, q, f, r, u, torque, late, 0 if fault is None else fault.code)
            if recorder is not None:
                recorder.append(rows[k])
            if progress is not None and written - reported >= every:
                progress(written - reported)
                reported = written
            if k == n or fault is not None:
                break
            k += 1
    except KeyboardInterrupt:
        supervisor.stop("interrupted", k, k * Ts, "interrupted by the user (Ctrl-C)")
    except ForcekitError as exc:
        supervisor.stop("backend error", k, k * Ts, f"{type(exc).__name__}: {exc}")
    except BaseException as exc:
        status, error = "error", exc
        raise
    finally:
        backend.stop()
        wall = time.perf_counter() - t0
        if gc_was_on:
            gc.enable()
        fault = supervisor.fault
        if fault is not None and error is None:
            status = "protective stop"
        if recorder is not None:
            if fault is not None:
                recorder.event("fault", fault=fault.to_dict())
            if error is not None:
                recorder.event("error", error=repr(error))
            try:
                recorder.close(status=status, cycles=written, wall_seconds=wall)
            except OSError:
                if error is None:       # else keep the exception already on its way out
                    raise
    if progress is not None and written > reported:
        progress(written - reported)
    kept = rows[: k + 1] if not math.isnan(rows[k, 0]) else rows[:k]    # an interrupted cycle
    return LoopReport(status=status, fault=fault, Ts=Ts, cycles=written, t=kept[:, 1].copy(),
                      position=kept[:, 2].copy(), force=kept[:, 3].copy(),
                      reference=kept[:, 4].copy(), command=kept[:, 5].copy(),
                      torque=kept[:, 6].copy(), late=kept[:, 7].copy(), clock=clock,
                      log=None if log is None else Path(log), wall_seconds=wall, meta=meta)
