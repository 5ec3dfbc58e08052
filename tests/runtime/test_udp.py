"""A robot over UDP: the locked run equal bit for bit to the in-process one, the realtime link,
the robot's watchdog, and killed processes on either side."""

from __future__ import annotations

import math
import os
import queue
import re
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

import forcekit
from forcekit.runtime import (Order, PeerUnreachable, RobotServer, RobotStopped, SafetyLimits,
                              SimulatedJoint, Status, UdpBackend, encode, read_log, run_loop)
from forcekit.studies import load_scenario

DURATION = 3.0          # s of fig5.4 (600 cycles): free motion, then the contact
CHANNELS = ("t", "position", "force", "reference", "command", "torque", "late", "missed", "dropout")


@pytest.fixture(scope="module")
def fig54():
    sc = load_scenario("fig5.4")
    spec = sc.runs[0]
    limits = SafetyLimits(torque=spec.controller.torque_limit, force=100.0)
    return sc, spec, limits


def _joint(fig54, cls=SimulatedJoint):
    sc, spec, _ = fig54
    return cls(sc.model, **sc.world(spec))


def _run(fig54, backend, clock, duration=DURATION, controller=None, limits=None, **kw):
    _, spec, default = fig54
    return run_loop(spec.controller if controller is None else controller, backend,
                    duration=duration, reference=spec.reference,
                    limits=default if limits is None else limits, clock=clock, **kw)


@pytest.fixture(scope="module")
def in_process(fig54):
    return _run(fig54, _joint(fig54), "simulated")


def _env() -> dict:
    src = str(Path(forcekit.__file__).resolve().parents[1])
    return dict(os.environ, PYTHONPATH=os.pathsep.join(p for p in (src, os.environ.get("PYTHONPATH")) if p))


def _wait_for(predicate, what: str, timeout: float) -> None:
    end = time.perf_counter() + timeout
    while not predicate():
        if time.perf_counter() > end:
            raise AssertionError(f"timed out after {timeout} s waiting for {what}")
        time.sleep(0.002)


class _Stepping:
    """A controller that calls ``hook(t)`` before each real step (at loop time t)."""

    def __init__(self, controller, hook) -> None:
        self._controller, self._hook = controller, hook

    def __getattr__(self, name):
        return getattr(self._controller, name)

    def step(self, state, m):
        self._hook(float(m[0]))
        return self._controller.step(state, m)


def test_a_locked_run_over_udp_equals_the_in_process_run_bit_for_bit(fig54, in_process):
    with RobotServer(_joint(fig54), clock="locked") as robot:
        report = _run(fig54, UdpBackend(robot.url, clock="locked"), "locked")
        _wait_for(lambda: robot.runs_done == 1, "the robot to end the run", 2.0)
    assert report.completed and in_process.completed
    for name in CHANNELS:
        assert np.array_equal(getattr(report, name), getattr(in_process, name)), name
    assert report.meta["clock"] == "locked" and report.cycles == in_process.cycles == 600
    assert robot.status is Status.ENDED and robot.counts["commands"] == 600
    assert robot.counts["malformed"] == robot.counts["foreign"] == 0


def test_the_locked_clock_is_refused_with_the_in_process_joint(fig54):
    with pytest.raises(ValueError, match="clock = 'locked' with backend SimulatedJoint"):
        _run(fig54, _joint(fig54), "locked")


def test_a_realtime_run_over_loopback_completes(fig54):
    # the supervisor tolerates a loaded test machine's scheduling; the link must carry the run
    limits = SafetyLimits(torque=fig54[1].controller.torque_limit, force=100.0, stale_cycles=20,
                          missed_deadlines=1000)
    with RobotServer(_joint(fig54), clock="realtime", watchdog=0.5) as robot:
        backend = UdpBackend(robot.url, clock="realtime", timeout=1.0)
        report = _run(fig54, backend, "realtime", duration=0.5, limits=limits)
    assert report.completed, report.fault
    # every period commanded, or skipped and counted by the loop's deadline policy
    assert report.cycles + report.counts["missed"] == 100 and report.clock == "realtime"
    # the robot kept its own schedule (every period stepped, or skipped and counted) ...
    assert robot.cycle + robot.counts["missed"] >= 95 and robot.counts["commands"] >= 50
    # ... and its states reached the loop period by period (a loaded machine delays a few)
    assert np.count_nonzero(report.dropout == 0) >= 50
    assert np.all(np.isfinite(report.position))


def test_the_robots_watchdog_stops_the_loop_with_its_reason(fig54):
    def stall(t):
        if abs(t - 0.25) < 1e-9:
            time.sleep(0.3)                   # the controller hangs for 6 watchdog times

    _, spec, _ = fig54
    with RobotServer(_joint(fig54), clock="locked", watchdog=0.05) as robot:
        report = _run(fig54, UdpBackend(robot.url, clock="locked"), "locked",
                      controller=_Stepping(spec.controller, stall))
        assert robot.status is Status.WATCHDOG
        assert "no valid command" in robot.reason and "watchdog 50 ms" in robot.reason
        assert robot.cycle == 50                # it stopped advancing at the stall
    assert not report.completed
    assert report.fault.kind == "robot stopped" and report.fault.cycle == 51
    assert "RobotStopped" in report.fault.message and "watchdog" in report.fault.message


class _Recording(SimulatedJoint):
    """A simulated joint that keeps every torque written to it."""

    def start(self, Ts, n_cycles):
        super().start(Ts, n_cycles)
        self.torques = []

    def write(self, torque):
        self.torques.append(float(torque))
        super().write(torque)


def test_a_realtime_robot_brakes_with_zero_torque_every_period(fig54):
    Ts = fig54[1].controller.Ts
    robot = RobotServer(_joint(fig54, _Recording), clock="realtime", watchdog=0.03)
    backend = UdpBackend(robot.url, clock="realtime", timeout=5.0)
    try:
        robot.start()
        backend.start(Ts, 400)
        m = np.full(backend.layout.size, np.nan)
        for _ in range(20):
            backend.read(m)
            backend.write(0.3)
            time.sleep(Ts)
        silent_from = time.time()
        _wait_for(lambda: robot.status is not Status.OK, "the robot to brake", 2.0)
        braked = next(e for e in robot.events if e["event"] == "watchdog")
        assert robot.status is Status.WATCHDOG
        assert braked["wall"] - silent_from <= 0.03 + 0.1
        cycle = robot.cycle
        _wait_for(lambda: robot.cycle >= cycle + 10, "ten periods of braking", 2.0)
        torques = robot.backend.torques
        assert max(torques[:braked["cycle"]]) == 0.3            # it was driven ...
        assert set(torques[braked["cycle"]:]) == {0.0}          # ... then zero torque every period
        with pytest.raises(RobotStopped, match="its watchdog fired") as info:
            for _ in range(100):
                backend.read(m)
                time.sleep(Ts / 2)
        assert info.value.status is Status.WATCHDOG
    finally:
        backend.stop()
        robot.close()


def test_an_unreachable_peer_is_a_clear_error_after_a_bounded_wait():
    import socket

    silent = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)   # bound, never answers
    try:
        silent.bind(("127.0.0.1", 0))
        port = silent.getsockname()[1]
        backend = UdpBackend(f"udp://127.0.0.1:{port}", connect_timeout=0.3)
        t0 = time.perf_counter()
        with pytest.raises(PeerUnreachable, match="unreachable peer .* no answer to HELLO within 0.3 s"):
            backend.start(0.005, 10)
        assert time.perf_counter() - t0 < 1.0
    finally:
        silent.close()
    backend = UdpBackend(f"udp://127.0.0.1:{port}", connect_timeout=5.0)
    t0 = time.perf_counter()
    with pytest.raises(PeerUnreachable, match="nothing listens there"):   # closed: refused at once
        backend.start(0.005, 10)
    assert time.perf_counter() - t0 < 1.0


def test_a_robot_refuses_a_run_it_cannot_serve(fig54):
    with RobotServer(_joint(fig54), clock="realtime") as robot:
        with pytest.raises(PeerUnreachable, match="refused the run"):
            UdpBackend(robot.url, clock="locked").start(0.005, 10)
        with pytest.raises(PeerUnreachable, match="refused the run"):
            UdpBackend(robot.url, clock="realtime", n_joints=2).start(0.005, 10)
        assert robot.status is Status.WAITING and robot.counts["unexpected"] == 2
        assert "locked clock" in robot.events[0]["message"]


# --- killed processes ------------------------------------------------------------------------------

def test_a_killed_controller_process_makes_the_robot_brake_within_its_watchdog(fig54, tmp_path):
    watchdog = 0.1
    robot = RobotServer(_joint(fig54), clock="realtime", watchdog=watchdog)
    proc = None
    try:
        robot.start()
        proc = subprocess.Popen(
            [sys.executable, "-m", "forcekit.cli", "run", "fig5.4", "--backend", robot.url,
             "--clock", "realtime", "--duration", "20", "--stale-cycles", "20",
             "--missed-deadlines", "1000"],
            env=_env(), cwd=tmp_path, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        _wait_for(lambda: robot.counts["commands"] >= 40, "the controller's commands", 60.0)
        assert robot.status is Status.OK
        proc.send_signal(signal.SIGKILL)
        killed = time.time()
        _wait_for(lambda: robot.status is not Status.OK, "the robot to brake", 2.0)
        braked = next(e for e in robot.events if e["event"] == "watchdog")
        assert robot.status is Status.WATCHDOG
        assert killed - 0.01 <= braked["wall"] <= killed + watchdog + 0.05
    finally:
        if proc is not None:
            proc.kill()
            proc.wait(10)
        robot.close()


def _robot_sim(*args, cwd):
    """A ``forcekit robot-sim`` process and its port (from its first line on stderr)."""
    proc = subprocess.Popen([sys.executable, "-m", "forcekit.cli", "robot-sim", *args], env=_env(),
                            cwd=cwd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    lines: queue.Queue = queue.Queue()
    threading.Thread(target=lambda: [lines.put(line) for line in proc.stderr], daemon=True).start()
    try:
        first = lines.get(timeout=60)
    except queue.Empty:
        proc.kill()
        raise AssertionError("robot-sim printed no address within 60 s") from None
    found = re.match(r"listening on udp://127\.0\.0\.1:(\d+)$", first.strip())
    if found is None:
        proc.kill()
        raise AssertionError(f"robot-sim's first line: {first!r}")
    return proc, int(found.group(1))


def test_a_killed_robot_process_stops_the_loop_naming_the_lost_robot(fig54, tmp_path):
    _, spec, _ = fig54
    limits = SafetyLimits(torque=spec.controller.torque_limit, force=100.0, stale_cycles=10,
                          missed_deadlines=1000)
    proc, port = _robot_sim("fig5.4", "--clock", "realtime", "--watchdog", "1", cwd=tmp_path)
    killed_at = []

    def kill(t):
        if not killed_at and t >= 0.3:
            proc.send_signal(signal.SIGKILL)
            proc.wait(10)
            killed_at.append(t)

    log = tmp_path / "run.fklog"
    try:
        report = _run(fig54, UdpBackend(f"udp://127.0.0.1:{port}", clock="realtime"), "realtime",
                      duration=5.0, controller=_Stepping(spec.controller, kill), limits=limits,
                      log=log)
    finally:
        proc.kill()
        proc.wait(10)
    assert killed_at, f"the robot was never killed: {report.fault}"
    fault = report.fault
    assert fault is not None and not report.completed
    assert fault.kind == "robot lost", fault
    assert "lost the robot at udp://127.0.0.1" in fault.message
    killed = int(np.flatnonzero(report.t == killed_at[0])[0])     # the cycle of the kill
    assert killed < fault.cycle <= killed + limits.stale_cycles + 1
    flight = read_log(log)
    # every cycle up to the one whose read found the robot gone (that cycle has no row)
    assert flight.complete and flight.rows == len(report.t) == fault.cycle
    for name in ("t", "position", "force", "torque"):
        assert np.array_equal(flight.columns[name], getattr(report, name), equal_nan=True), name
    assert flight.summary()["fault"]["fault"]["kind"] == "robot lost"


def test_a_robot_serves_one_controller_per_run(fig54):
    import socket

    Ts = fig54[1].controller.Ts
    with RobotServer(_joint(fig54), clock="locked", watchdog=5.0) as robot:
        first = UdpBackend(robot.url, clock="locked")
        first.start(Ts, 5)
        m = np.full(first.layout.size, np.nan)
        assert first.read(m)
        with pytest.raises(PeerUnreachable, match="no answer"):       # one run at a time
            UdpBackend(robot.url, clock="locked", connect_timeout=0.2).start(Ts, 5)
        assert robot.counts["foreign"] >= 1                           # its HELLOs: not the peer
        foreign = robot.counts["foreign"]
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as stranger:
            stranger.sendto(encode(Order(99, np.array([0.5]))), robot.address)   # valid, foreign
            _wait_for(lambda: robot.counts["foreign"] > foreign, "the stranger's command counted", 2.0)
        assert robot.cycle == 0
        for _ in range(5):
            first.write(0.1)
            assert first.read(m)
        first.stop()
        _wait_for(lambda: robot.runs_done == 1, "the first run to end", 2.0)
        second = UdpBackend(robot.url, clock="locked")                 # a new controller, a new run
        second.start(Ts, 5)
        assert second.read(m) and robot.cycle == 0 and robot.status is Status.OK
        second.stop()


@pytest.mark.parametrize("mode", ["position", "velocity"])
def test_a_reference_backend_is_never_sent_a_zero_reference_on_stopping(mode, monkeypatch):
    # a zero position (or velocity) reference is a place to go, not a stop: only stop() is called
    from forcekit.runtime._loop import _safe_stop

    backend = UdpBackend("udp://127.0.0.1:9", mode=mode)
    calls = []
    monkeypatch.setattr(backend, "write", lambda value: calls.append(("write", value)))
    monkeypatch.setattr(backend, "stop", lambda: calls.append(("stop",)))
    assert backend.command_mode == mode
    assert _safe_stop(backend, False) == {}
    assert calls == [("stop",)]
    torque = UdpBackend("udp://127.0.0.1:9")
    monkeypatch.setattr(torque, "write", lambda value: calls.append(("write", value)))
    monkeypatch.setattr(torque, "stop", lambda: calls.append(("stop",)))
    _safe_stop(torque, False)
    assert calls[1:] == [("write", 0.0), ("stop",)]


@pytest.mark.parametrize("bad", [0.0, -1.0, math.nan, math.inf, True, "1"])
def test_times_that_are_not_positive_numbers_are_refused_by_name(bad, fig54):
    from forcekit import ParameterError

    for make, name in ((lambda: UdpBackend("udp://127.0.0.1:9", timeout=bad), "timeout"),
                       (lambda: UdpBackend("udp://127.0.0.1:9", connect_timeout=bad), "connect_timeout"),
                       (lambda: RobotServer(_joint(fig54), watchdog=bad), "watchdog"),
                       (lambda: RobotServer(_joint(fig54), start_timeout=bad), "start_timeout")):
        with pytest.raises(ParameterError, match=f"^{name} = "):
            make()
