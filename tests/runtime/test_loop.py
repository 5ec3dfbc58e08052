"""The fixed-rate loop: the simulator's controllers against a simulated joint, supervised and logged."""

from __future__ import annotations

import math
import os
import signal as sig
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

import forcekit
from forcekit import ParameterError
from forcekit.control import ImpedanceController, SignalLayout
from forcekit.models import ContactSpring, ForceSensor, PositionSensor, irb2000_joint1
from forcekit.runtime import (FAULT_CODES, RobotBackend, SafetyLimits, SimulatedJoint, read_log,
                              run_loop)
from forcekit.simulation import simulate
from forcekit.studies import load_scenario

SRC = str(Path(forcekit.__file__).resolve().parents[1])
SCENARIOS = ("fig5.4", "fig5.6", "fig6.3", "fig6.7", "fig6.9")   # every built-in law


def _fig54(**kw):
    """The impedance loop of Fig 5.4 (K = 5, D = 1, PI) against the screen at 7 rad."""
    ctrl = ImpedanceController(K=5.0, D=1.0, Kc=0.02, Ti=2.0, torque_limit=0.6)
    world = dict(contact=ContactSpring(k=5.0, lever_arm=0.006), surface=7.0)
    world.update(kw)
    return ctrl, world


def _joint(world, **extra):
    return SimulatedJoint(irb2000_joint1(), **world, **extra)


# --- the very same controller object: loop == simulator -----------------------------------

@pytest.mark.parametrize("name", SCENARIOS)
def test_every_built_in_law_runs_unchanged_in_the_loop(name):
    # The loop over the simulated joint (simulated clock) against the Python simulator:
    # the same controller object, the same plant propagation; identical to the last bit.
    sc = load_scenario(name)
    spec = sc.runs[0]
    duration = min(spec.duration, 4.0)
    world = sc.world(spec)
    ref = simulate(sc.model, spec.controller, duration=duration, reference=spec.reference,
                   engine="python", **world)
    joint = SimulatedJoint(sc.model, **world)
    rep = run_loop(spec.controller, joint, duration=duration, reference=spec.reference,
                   clock="simulated")
    assert rep.completed and rep.cycles == ref.t.size - 1
    np.testing.assert_array_equal(rep.t, ref.t)
    np.testing.assert_array_equal(rep.position, ref.position_measured)
    np.testing.assert_array_equal(rep.force, ref.force_measured)
    np.testing.assert_array_equal(rep.command[:-1], ref.u[:-1])
    np.testing.assert_array_equal(joint.states, ref.x)
    assert rep.command[-1] == 0.0 and rep.torque[-1] == 0.0      # the loop's own zero at the end


def test_loop_matches_the_compiled_simulator_with_sensor_models():
    ctrl, world = _fig54(position_sensor=PositionSensor(resolution=1e-4, ripple=((2, 3e-3, 0.0),)),
                         force_sensor=ForceSensor(noise_std=0.05, seed=3))
    ref = simulate(irb2000_joint1(), ctrl, duration=5.0, reference=10.0, **world)
    joint = _joint(world)
    rep = run_loop(ctrl, joint, duration=5.0, reference=10.0, clock="simulated")
    np.testing.assert_allclose(rep.position, ref.position_measured, rtol=0, atol=1e-9)
    np.testing.assert_allclose(rep.force, ref.force_measured, rtol=0, atol=1e-9)
    np.testing.assert_allclose(rep.command[:-1], ref.u[:-1], rtol=0, atol=1e-9)
    np.testing.assert_allclose(joint.states, ref.x, rtol=0, atol=1e-9)
    assert len(joint.events) == ref.events.shape[0] > 0           # the same contact switches


# --- the supervisor --------------------------------------------------------------------------

def test_force_limit_makes_a_protective_stop():
    ctrl, world = _fig54()
    joint = _joint(world)
    rep = run_loop(ctrl, joint, duration=10.0, reference=10.0, clock="simulated",
                   limits=SafetyLimits(force=5.0))           # the loop settles at 7.5 N
    assert rep.status == "protective stop" and rep.fault.kind == "force limit"
    k = rep.fault.cycle
    assert rep.force[k] > 5.0 and np.all(rep.force[:k] <= 5.0)
    assert rep.fault.value == rep.force[k] and rep.fault.limit == 5.0
    assert rep.torque[k] == 0.0 and rep.command[k] == 0.0    # the loop's zero, not asked of the law
    assert rep.cycles == k and joint.stopped and rep.t.size == k + 1


def test_position_and_velocity_limits():
    ctrl, world = _fig54()
    rep = run_loop(ctrl, _joint(world), duration=5.0, reference=10.0, clock="simulated",
                   limits=SafetyLimits(position=(-1.0, 4.0)))
    assert rep.fault.kind == "position limit" and rep.position[rep.fault.cycle] > 4.0
    assert rep.fault.limit == 4.0
    rep = run_loop(ctrl, _joint(world), duration=5.0, reference=10.0, clock="simulated",
                   limits=SafetyLimits(velocity=2.0))
    k = rep.fault.cycle
    assert rep.fault.kind == "velocity limit"
    v = np.diff(rep.position[: k + 1]) / ctrl.Ts
    assert abs(v[-1]) > 2.0 and np.all(np.abs(v[:-1]) <= 2.0)


def test_saturation_and_slew_rate_shape_the_torque_not_the_command():
    ctrl, world = _fig54()
    ctrl = ImpedanceController(K=5.0, D=1.0, Kc=0.02, Ti=2.0)      # no limit of its own
    rep = run_loop(ctrl, _joint(world), duration=3.0, reference=10.0, clock="simulated",
                   limits=SafetyLimits(torque=0.3, torque_rate=20.0))
    tau = rep.torque[:-1]
    assert rep.completed and np.max(np.abs(tau)) == 0.3
    assert np.max(np.abs(np.diff(np.concatenate([[0.0], tau])))) <= 20.0 * ctrl.Ts * (1 + 1e-12)
    assert np.max(np.abs(rep.command[:-1])) > 0.3        # the controller asked for more


class _Flaky(RobotBackend):
    """A simulated joint whose measurements stop arriving from a given cycle on."""

    def __init__(self, joint, lost_from):
        self.joint, self.lost_from, self.k = joint, lost_from, 0
        self.stopped = False

    def start(self, Ts, n):
        self.joint.start(Ts, n)

    def read(self, m):
        fresh = self.joint.read(m)
        if self.k >= self.lost_from:
            if self.k % 2:
                m[1] = math.nan          # garbage or nothing: both count as stale
            return False
        return fresh

    def write(self, torque):
        self.k += 1
        self.joint.write(torque)

    def stop(self):
        self.stopped = True


def test_stale_measurements_are_held_then_stop_the_loop():
    ctrl, world = _fig54()
    backend = _Flaky(_joint(world), lost_from=100)
    rep = run_loop(ctrl, backend, duration=5.0, reference=10.0, clock="simulated",
                   limits=SafetyLimits(stale_cycles=4))
    assert rep.fault.kind == "stale measurement" and rep.fault.cycle == 100 + 4
    np.testing.assert_array_equal(rep.position[100:105], rep.position[99])   # held
    assert backend.stopped


class _Broken:
    Ts = 0.005

    def initial_state(self, q, r):
        return np.zeros(1)

    def step(self, state, m):
        state[0] += 1
        if state[0] == 20:
            return math.nan
        return 0.01


def test_a_non_finite_command_is_a_fault_and_never_applied():
    rep = run_loop(_Broken(), _joint(_fig54()[1]), duration=1.0, clock="simulated")
    assert rep.fault.kind == "invalid command" and rep.fault.cycle == 19
    assert rep.torque[19] == 0.0 and rep.cycles == 19


class _Interrupting(_Broken):
    def step(self, state, m):
        state[0] += 1
        if state[0] == 10:
            raise KeyboardInterrupt
        return 0.0


def test_ctrl_c_stops_safely_and_closes_the_log(tmp_path):
    path = tmp_path / "run.fklog"
    joint = _joint(_fig54()[1])
    rep = run_loop(_Interrupting(), joint, duration=1.0, clock="simulated", log=path)
    assert rep.fault.kind == "interrupted" and joint.stopped
    log = read_log(path)
    assert log.complete and log.rows == 9
    kinds = [e["event"] for e in log.events]
    assert kinds[0] == "start" and "fault" in kinds and kinds[-1] == "close"


class _Slow(_Broken):
    def step(self, state, m):
        time.sleep(3 * self.Ts)        # every cycle overruns: the next starts late
        return 0.0


def test_deadline_watchdog_with_the_realtime_clock():
    # every step lasts three periods: the two that wholly elapse after each are skipped
    # (more on a busy machine), never fired back to back; 5 tolerated -> stop at cycle 3
    rep = run_loop(_Slow(), _joint(_fig54()[1]), duration=2.0, clock="realtime",
                   limits=SafetyLimits(missed_deadlines=5))
    assert rep.fault.kind == "missed deadlines" and rep.fault.cycle in (2, 3)
    assert np.all(rep.missed[1:] >= 2) and rep.counts["missed"] == int(np.sum(rep.missed))
    assert np.all(rep.late < _Slow.Ts)                 # every start on a period boundary
    np.testing.assert_allclose(rep.t / _Slow.Ts, np.round(rep.t / _Slow.Ts), rtol=0, atol=1e-9)


def test_realtime_run_keeps_every_cycle():
    ctrl, world = _fig54()
    ctrl = ImpedanceController(K=5.0, D=1.0, Kc=0.02, Ti=2.0, torque_limit=0.6, Ts=0.001)
    rep = run_loop(ctrl, _joint(world), duration=0.3, reference=10.0, clock="realtime",
                   limits=SafetyLimits(missed_deadlines=10**6))    # timing is a benchmark's job
    # a busy machine may make it skip periods (never burst): cycles + missed periods = 300
    assert rep.completed and rep.cycles + rep.timing()["missed"] == 300 and rep.clock == "realtime"
    assert np.all(rep.late >= 0) and set(rep.timing()) == {"median", "p99", "max", "missed"}
    assert rep.wall_seconds >= 0.3 * (1 - 1e-6)


# --- the flight log ----------------------------------------------------------------------------

def test_every_cycle_is_in_the_log(tmp_path):
    ctrl, world = _fig54()
    path = tmp_path / "run.fklog"
    rep = run_loop(ctrl, _joint(world), duration=2.0, reference=10.0, clock="simulated", log=path,
                   limits=SafetyLimits(force=5.0), meta={"operator": "test"})
    log = read_log(path)
    assert log.complete and not log.truncated and log.rows == rep.t.size
    for col, arr in (("t", rep.t), ("position", rep.position), ("command", rep.command),
                     ("torque", rep.torque)):
        np.testing.assert_array_equal(log.columns[col], arr)
    assert log.columns["fault"][-1] == rep.fault.code and FAULT_CODES[rep.fault.code] == "force limit"
    assert log.meta["Ts"] == ctrl.Ts and log.meta["limits"]["force"] == 5.0
    assert log.meta["operator"] == "test"
    fault = [e for e in log.events if e["event"] == "fault"]
    assert fault and fault[0]["fault"]["kind"] == "force limit"


_CRASH = """
import sys
from forcekit.control import ImpedanceController, SignalLayout
from forcekit.models import ContactSpring, irb2000_joint1
from forcekit.runtime import SafetyLimits, SimulatedJoint, run_loop
ctrl = ImpedanceController(K=5.0, D=1.0, Kc=0.02, Ti=2.0, torque_limit=0.6, Ts=0.001)
joint = SimulatedJoint(irb2000_joint1(), contact=ContactSpring(k=5.0, lever_arm=0.006), surface=7.0)
run_loop(ctrl, joint, duration=120.0, reference=10.0, clock="realtime", log=sys.argv[1],
         limits=SafetyLimits(missed_deadlines=10**6, io_timeout=60.0))   # survive a loaded machine
"""


def test_the_log_survives_a_kill_of_the_running_loop(tmp_path):
    path = tmp_path / "crash.fklog"
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(p for p in (SRC, os.environ.get("PYTHONPATH")) if p))
    proc = subprocess.Popen([sys.executable, "-c", _CRASH, str(path)], env=env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and proc.poll() is None:
            if path.exists() and path.stat().st_size > 60_000:       # several batches on disk
                break
            time.sleep(0.05)
        assert proc.poll() is None, proc.stderr.read().decode()
        os.kill(proc.pid, sig.SIGKILL)
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
    log = read_log(path)
    assert not log.complete and log.rows >= 300
    np.testing.assert_array_equal(log.columns["cycle"], np.arange(log.rows))
    slots = np.arange(log.rows) + np.cumsum(log.columns["missed"])    # skipped periods
    np.testing.assert_allclose(log.columns["t"], slots * 0.001, rtol=0, atol=1e-12)
    assert np.all(np.isfinite(log.columns["torque"])) and np.all(log.columns["fault"] == 0)
    assert [e["event"] for e in log.events] == ["start"]


# --- bad input -----------------------------------------------------------------------------------

def test_bad_arguments_are_parameter_errors(tmp_path):
    ctrl, world = _fig54()
    joint = _joint(world)
    with pytest.raises(ParameterError, match="controller"):
        run_loop(object(), joint, duration=1.0)
    with pytest.raises(ParameterError, match="RobotBackend"):
        run_loop(ctrl, object(), duration=1.0)
    with pytest.raises(ParameterError, match="clock"):
        run_loop(ctrl, joint, duration=1.0, clock="fast")
    with pytest.raises(ParameterError, match="duration"):
        run_loop(ctrl, joint, duration=-1.0)
    truth = ImpedanceController(K=5.0, D=1.0, Kc=0.02, velocity="true")
    with pytest.raises(ParameterError, match="true state"):
        run_loop(truth, joint, duration=1.0, clock="simulated")
    ok = run_loop(truth, _joint(world, allow_true_state=True), duration=0.1, clock="simulated")
    assert ok.completed
    existing = tmp_path / "old.fklog"
    existing.write_bytes(b"precious")
    with pytest.raises(ParameterError, match="exists"):
        run_loop(ctrl, joint, duration=1.0, log=existing, clock="simulated")
    assert existing.read_bytes() == b"precious"


@pytest.mark.parametrize("kwargs, text", [
    ({"torque": 0.0}, "SafetyLimits.torque"), ({"force": -1.0}, "SafetyLimits.force"),
    ({"position": (1.0, 0.0)}, "low < high"), ({"position": (0.0,)}, "SafetyLimits.position"),
    ({"velocity": float("nan")}, "SafetyLimits.velocity"),
    ({"stale_cycles": 0}, "stale_cycles"), ({"missed_deadlines": 1.5}, "missed_deadlines"),
])
def test_bad_limits(kwargs, text):
    with pytest.raises(ParameterError, match=text):
        SafetyLimits(**kwargs)


def test_simulated_joint_checks_its_world_at_once():
    with pytest.raises(ParameterError, match="contact"):
        SimulatedJoint(irb2000_joint1(), contact="spring")
    joint = SimulatedJoint(irb2000_joint1())
    with pytest.raises(ParameterError, match="start"):
        joint.read(np.empty(SignalLayout(1).size))


class _WontStart(_Flaky):
    def start(self, Ts, n):
        raise ParameterError("the robot is not ready")


def test_a_backend_that_fails_to_start_leaves_a_closed_log(tmp_path):
    path = tmp_path / "nostart.fklog"
    ctrl, world = _fig54()
    with pytest.raises(ParameterError, match="not ready"):
        run_loop(ctrl, _WontStart(_joint(world), 0), duration=1.0, log=path, clock="simulated")
    log = read_log(path)
    assert log.complete and log.rows == 0
    assert [e["event"] for e in log.events] == ["error", "close"]
