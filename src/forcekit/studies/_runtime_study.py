"""The runtime in the report: the thesis' controllers in the fixed-rate loop.

Registered as the scenario ``runtime-loop``.

* **Same object, same trajectory.**  The controllers of Fig 5.4 (PI impedance,
  differentiated position) and Fig 6.3 (observer-based impedance) are stepped
  by :func:`~forcekit.runtime.run_loop` against the simulated joint (simulated
  clock) and by the Python simulator: the largest difference of measured
  position, command and plant state must be exactly 0.
* **Protective stop.**  The Fig 5.4 loop with a force limit of 5 N (it would
  settle at 7.5 N, eq. (5.6)) must stop at the first sample above the limit and
  apply no torque from then on.
* **Crash survival.**  Its flight log, cut inside a record batch as a crash
  would leave it, must give back exactly the rows of the whole batches before
  the cut.
* **Schedule** (notes only, timing is the benchmark's business): one second at
  200 Hz in real time, how late the cycles started.

References
----------
Henriksson 2000, ch. 5-7 (the laws and the 200 Hz set-up); libfranka's
real-time loop (the supervisor's model).
"""

from __future__ import annotations

import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from .._core.errors import ParameterError
from ..runtime import SafetyLimits, SimulatedJoint, read_log, run_loop
from ..simulation import simulate
from ..studies import CheckResult, ScenarioOutcome, load_scenario
from ._figure_specs import FigureSpec

__all__ = ["RuntimeStudy"]

NAME = "runtime-loop"
FORCE_LIMIT = 5.0          # N, below the 7.5 N the Fig 5.4 loop settles at
_SOURCE_SAME = "the very same controller object in the loop and in the simulator (tests/runtime)"


def _check(id_: str, run: str, quantity: str, value: float, bound: float, source: str) -> CheckResult:
    # the thesis runs its laws on the robot's real-time system (ch. 3); none of these is its number
    return CheckResult(id_, NAME, quantity, float(value), None, {"bound": bound},
                       bool(value <= bound), source, run, status="consistency",
                       reason="forcekit's runtime against its own simulator, supervisor and log")


def _same_trajectory(name: str, duration: float) -> tuple[CheckResult, Any]:
    sc = load_scenario(name)
    spec = sc.runs[0]
    sim = simulate(spec.world, spec.controller, duration=duration, reference=spec.reference,
                   engine="python")
    joint = SimulatedJoint(spec.world)
    rep = run_loop(spec.controller, joint, duration=duration, reference=spec.reference,
                   clock="simulated")
    diff = max(float(np.max(np.abs(rep.position - sim.position_measured))),
               float(np.max(np.abs(rep.command[:-1] - sim.u[:-1]))),
               float(np.max(np.abs(joint.states - sim.x))))
    check = _check(f"loop = simulator: {name} ({spec.label})", spec.label,
                   "largest |difference| of measured position, command and state", diff, 0.0,
                   _SOURCE_SAME)
    return check, (name, spec.label, rep)


class RuntimeStudy:
    """The fixed-rate loop, its supervisor and its log on the thesis' controllers."""

    name = NAME
    title = "Runtime: the thesis' controllers in the fixed-rate loop, supervised and logged"
    source = "Henriksson 2000, ch. 5-7 (controllers); forcekit.runtime"

    def __init__(self, realtime_seconds: float = 1.0) -> None:
        self.realtime_seconds = realtime_seconds

    def run(self, progress: Callable[[int], Any] | None = None) -> ScenarioOutcome:
        checks, notes = [], []
        for name in ("fig5.4", "fig6.3"):
            check, _ = _same_trajectory(name, 4.0)
            checks.append(check)
        if progress is not None:
            progress(1)
        sc = load_scenario("fig5.4")
        spec = sc.runs[0]
        with tempfile.TemporaryDirectory() as tmp:
            path = Path(tmp) / "stop.fklog"
            stop = run_loop(spec.controller, SimulatedJoint(spec.world),
                            duration=spec.duration, reference=spec.reference, clock="simulated",
                            limits=SafetyLimits(force=FORCE_LIMIT), log=path,
                            meta={"scenario": "fig5.4", "run": spec.label})
            k = stop.fault.cycle if stop.fault is not None else stop.t.size - 1
            before = int(np.sum(stop.force[:k] > FORCE_LIMIT))
            ok = stop.fault is not None and stop.fault.kind == "force limit" and stop.torque[k] == 0
            checks.append(_check("protective stop at the first sample above the force limit",
                                 spec.label, "samples above the limit before the stop "
                                 "(nan-free stop with zero torque required)",
                                 before if ok else np.inf, 0.0,
                                 "forcekit.runtime.SafetyLimits(force=5): the loop settles at 7.5 N, "
                                 "eq. (5.6)"))
            full = Path(tmp) / "full.fklog"
            run_loop(spec.controller, SimulatedJoint(spec.world), duration=4.0,
                     reference=spec.reference, clock="simulated", log=full)
            checks.append(self._cut_log(full, Path(tmp)))
        if progress is not None:
            progress(1)
        timing = self._realtime(sc, spec)
        notes.append(f"Protective stop at t = {stop.t[k]:.3f} s (force {stop.force[k]:.3f} N > "
                     f"{FORCE_LIMIT:g} N), after {stop.cycles} cycles; torque 0 from then on. "
                     f"Real time, {self.realtime_seconds:g} s at {1 / spec.controller.Ts:g} Hz: "
                     f"cycles started {timing['median'] * 1e6:.0f} us late (median), "
                     f"{timing['p99'] * 1e6:.0f} us (99th percentile), {timing['max'] * 1e6:.0f} us "
                     f"at worst, {timing['missed']} periods missed (skipped after overruns, never "
                     f"caught up), on this (shared) "
                     f"machine; benchmarks/bench_runtime.py measures it against a sleep-to-deadline loop.")
        if progress is not None:
            progress(1)
        return ScenarioOutcome(NAME, self.title, self.source, (), tuple(checks),
                               (FigureSpec(NAME, "protective-stop", {"rep": stop, "force_limit": FORCE_LIMIT}),),
                               notes=" ".join(notes))

    @staticmethod
    def _cut_log(path: Path, tmp: Path) -> CheckResult:
        log = read_log(path)
        data = path.read_bytes()
        cut = tmp / "cut.fklog"
        # the middle of the file lies inside some record batch: what a crash mid-write leaves
        cut.write_bytes(data[: len(data) // 2])
        try:
            part = read_log(cut)
        except ParameterError:          # the cut fell inside the schema: nothing to compare
            value = np.inf
        else:
            n = part.rows
            mismatch = sum(int(np.sum(part.columns[c] != log.columns[c][:n])) for c in log.columns)
            value = mismatch if (part.truncated and 0 < n < log.rows) else np.inf
        return _check("a log cut mid-write reads back as its intact prefix", "flight log",
                      "rows differing from the full log's (a truncated prefix required)", value, 0.0,
                      "forcekit.runtime.read_log: Arrow IPC stream, batches flushed as written")

    def _realtime(self, sc, spec) -> dict[str, float]:
        rep = run_loop(spec.controller, SimulatedJoint(spec.world),
                       duration=self.realtime_seconds, reference=spec.reference, clock="realtime",
                       limits=SafetyLimits(missed_deadlines=10**9))
        return rep.timing()
