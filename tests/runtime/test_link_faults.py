"""Faults injected end to end: the real loop, the UDP link, the robot server in a thread.

Each test hosts fig5.4's simulated joint in a RobotServer (wrapped in SensorFaults for
sensor faults), drives it through a UdpBackend (a LossyRelay between them for network
faults), and checks that the supervisor (or the robot) stops within one cycle of the
detection with the right reason in the flight log, and that the log has every row.
Locked clocks where timing does not matter (the run is then deterministic, and compared
with the same run in process); realtime clocks where it does.
"""

from __future__ import annotations

import gc
import time

import numpy as np
import pytest

from forcekit.runtime import (FAULT_CODES, Impairment, LossyRelay, RobotServer, SafetyLimits,
                              SensorFaults, SimulatedJoint, Status, UdpBackend, read_log, run_loop)
from forcekit.studies import load_scenario

Ts = 0.005
DURATION = 0.5                 # 100 cycles
AT, AT_K = 0.2, 40             # faults start at cycle 40
REALTIME = 0.3                 # the realtime runs that complete: 60 cycles
LOOP_LOCKED = "locked"         # the loop does not wait; the locked backend waits for each answer
#: what each sensor fault needs to be detectable: a torque limit (stuck encoder), a force
#: limit (overload), a velocity limit (spike); the stale watchdog is on by default
LIMITS = SafetyLimits(torque=0.6, force=50.0, velocity=30.0)
COLUMNS = ("cycle", "t", "position", "force", "reference", "command", "torque", "dropout", "fault")


@pytest.fixture(scope="module", autouse=True)
def _frozen_heap():
    """The realtime loop runs the garbage collector once before its clock starts: over the
    test session's heap, frozen here (gc.freeze), that costs nothing instead of a few
    tenths of a second per run."""
    gc.collect()
    gc.freeze()
    yield
    gc.unfreeze()


@pytest.fixture(scope="module")
def fig54():
    sc = load_scenario("fig5.4")
    return sc, sc.runs[0]


class Joint(SimulatedJoint):
    """fig5.4's joint, recording the torques applied to it (and when)."""

    def __init__(self, fig54):
        sc, spec = fig54
        super().__init__(sc.model, **sc.world(spec))
        self.torques, self.walls = [], []

    def write(self, torque):
        self.torques.append(float(torque))
        self.walls.append(time.perf_counter())
        super().write(torque)


def _run(fig54, backend, path, *, clock=LOOP_LOCKED, limits=LIMITS, duration=DURATION):
    _, spec = fig54
    return run_loop(spec.controller, backend, duration=duration, reference=spec.reference,
                    limits=limits, log=path, clock=clock)


def _in_process(fig54, tmp_path, faults=(), limits=LIMITS):
    """The same run without the link: (report, the joint, log)."""
    joint = Joint(fig54)
    path = tmp_path / "in-process.fklog"
    rep = _run(fig54, SensorFaults(joint, faults), path, clock="simulated", limits=limits)
    return rep, joint, read_log(path)


@pytest.fixture(scope="module")
def clean(fig54, tmp_path_factory):
    """The fault-free run in process: (the joint, log)."""
    _, joint, log = _in_process(fig54, tmp_path_factory.mktemp("clean"))
    return joint, log


def _every_row(rep, path):
    """The log has every row the report has, in order, and the stop's fault in its events."""
    log = read_log(path)
    assert log.complete
    np.testing.assert_array_equal(log.columns["cycle"], np.arange(rep.t.size))
    for name in ("t", "position", "force", "torque"):
        np.testing.assert_array_equal(log.columns[name], getattr(rep, name))
    if rep.fault is not None:
        faults = [e["fault"] for e in log.events if e["event"] == "fault"]
        assert len(faults) == 1 and faults[0]["kind"] == rep.fault.kind
        assert faults[0]["message"] == rep.fault.message
    return log


def _same_log(a, b):
    for name in COLUMNS:
        np.testing.assert_array_equal(a.columns[name], b.columns[name], err_msg=name)


# --- sensor faults on the robot side, through the locked link --------------------------------

SENSOR = [
    ("dropout@0.2", "stale measurement", AT_K + 3, 1),
    ("nan@0.2", "stale measurement", AT_K + 3, 2),
    ("spike@0.2:0.5", "velocity limit", AT_K, 0),
    ("stuck@0.2", "encoder stuck", None, 0),
    ("overload@0.2:120", "force limit", AT_K, 0),
]


@pytest.mark.parametrize("spec, kind, cycle, code", SENSOR, ids=[s[0] for s in SENSOR])
def test_sensor_faults_through_the_link(fig54, tmp_path, spec, kind, cycle, code):
    ref, ref_joint, ref_log = _in_process(fig54, tmp_path, [spec])
    joint = Joint(fig54)
    path = tmp_path / "link.fklog"
    with RobotServer(SensorFaults(joint, [spec]), clock="locked") as robot:
        rep = _run(fig54, UdpBackend(robot.url, clock="locked"), path)
    assert rep.fault is not None and rep.fault.kind == kind
    assert rep.fault.cycle == (ref.fault.cycle if cycle is None else cycle)
    assert rep.dropout[AT_K] == code
    log = _every_row(rep, path)
    _same_log(log, ref_log)                     # the link changes nothing, the fault included
    assert FAULT_CODES[int(log.columns["fault"][-1])] == kind
    # the robot applied the commands up to the detection, then the loop's zero: nothing more
    assert joint.torques == ref_joint.torques and joint.torques[-1] == 0.0
    assert len(joint.torques) == rep.fault.cycle + 1
    np.testing.assert_array_equal(joint.states, ref_joint.states)


# --- network faults through the relay ---------------------------------------------------------

def _relayed(fig54, tmp_path, *, robot_clock="locked", backend_kw=None, robot_kw=None,
             loop_clock=None, limits=LIMITS, duration=DURATION, settle=False, **relay_kw):
    """One run through a LossyRelay: (report, log path, robot, backend, relay, joint);
    ``settle``: wait (at most 2 s) for the robot to end the run before closing it."""
    joint = Joint(fig54)
    path = tmp_path / "relayed.fklog"
    with RobotServer(joint, clock=robot_clock, **(robot_kw or {})) as robot, \
            LossyRelay(robot.address, **relay_kw) as relay:
        backend = UdpBackend(f"udp://{relay.address[0]}:{relay.address[1]}", clock=robot_clock,
                             **(backend_kw or {}))
        clock = loop_clock or (LOOP_LOCKED if robot_clock == "locked" else "realtime")
        rep = _run(fig54, backend, path, clock=clock, limits=limits, duration=duration)
        deadline = time.monotonic() + 2.0
        while settle and robot.runs_done < 1 and time.monotonic() < deadline:
            time.sleep(1e-3)
    return rep, path, robot, backend, relay, joint


def test_late_packets_change_nothing_under_a_locked_clock(fig54, clean, tmp_path):
    # every packet of cycles 40-49 two periods late: the locked robot waits for them
    ref_joint, ref_log = clean
    rep, path, robot, _, relay, joint = _relayed(
        fig54, tmp_path, schedule=[Impairment("delay", AT_K, 10, value=2 * Ts, clock="cycle")])
    assert rep.completed
    assert relay.counts["to_robot"]["delayed"] > 0 and relay.counts["to_controller"]["delayed"] > 0
    _same_log(_every_row(rep, path), ref_log)
    np.testing.assert_array_equal(joint.states, ref_joint.states)   # the robot moved the same


def test_a_packet_later_than_the_link_timeout_stops_the_loop(fig54, tmp_path):
    # the STATE of cycle 40 comes 0.2 s late, the controller waits at most 50 ms for it
    rep, path, _, backend, relay, _ = _relayed(
        fig54, tmp_path, backend_kw=dict(timeout=0.05),
        schedule=[Impairment("delay", AT_K, 1, value=0.2, clock="cycle", direction="to_controller")])
    assert rep.fault.kind == "robot lost" and rep.fault.cycle == AT_K
    assert "no answer to command 40 within 50 ms" in rep.fault.message
    log = _every_row(rep, path)
    assert log.columns["cycle"][-1] == AT_K - 1          # the cycle that read nothing has no row


def test_late_packets_in_real_time_trip_the_stale_watchdog(fig54, tmp_path):
    # every STATE from t = 0.2 s on 200 ms late: the loop reads nothing fresh for 40 periods;
    # the stale watchdog (20 tolerated here, robust to a loaded machine) stops it at the 21st
    limits = SafetyLimits(torque=0.6, force=50.0, stale_cycles=20, missed_deadlines=1000)
    rep, path, *_ = _relayed(
        fig54, tmp_path, robot_clock="realtime", limits=limits, backend_kw=dict(timeout=1.0),
        robot_kw=dict(watchdog=1.0), duration=1.0,        # (it stops at about 0.3 s)
        schedule=[Impairment("delay", AT, value=0.2, direction="to_controller")])
    _stale_stop(rep, path, limits)


def _stale_stop(rep, path, limits):
    """A stale-measurement stop at the first cycle beyond the tolerated streak."""
    assert rep.fault.kind == "stale measurement"
    log = _every_row(rep, path)
    k = rep.fault.cycle
    fresh = np.flatnonzero(log.columns["dropout"] == 0)
    start = fresh[-1] + 1                                   # the stale streak the stop ends
    assert k == start + limits.stale_cycles                 # stopped at its first intolerable cycle
    # the streak began with the fault (later if the robot's clock fell behind on a loaded
    # machine; a state of the period before, itself late, may join it)
    assert log.columns["t"][start] >= AT - 2 * Ts
    assert log.columns["fault"][-1] == rep.fault.code


def test_a_lost_packet_stops_a_locked_run_with_its_reason(fig54, tmp_path):
    # the locked controller cannot go on without the answer: the first lost packet stops it
    for direction in ("to_robot", "to_controller"):
        rep, path, robot, _, relay, joint = _relayed(
            fig54, tmp_path, backend_kw=dict(timeout=0.05),
            schedule=[Impairment("drop", AT_K, 1, clock="cycle", direction=direction)])
        assert relay.counts[direction]["dropped"] >= 1    # (the loop's zero on stopping too)
        assert rep.fault.kind == "robot lost" and rep.fault.cycle == AT_K + (direction == "to_robot")
        assert "no answer to command" in rep.fault.message
        _every_row(rep, path)
        (path.parent / (path.name + ".events.jsonl")).unlink()
        path.unlink()


def test_a_burst_of_lost_packets_in_real_time_is_a_stale_stop(fig54, tmp_path):
    # "drop every STATE from t = 0.2 s for 500 ms": the loop reads nothing fresh (the
    # stale watchdog tolerates 20 cycles here: a loaded machine's pauses are not the test)
    limits = SafetyLimits(torque=0.6, force=50.0, stale_cycles=20, missed_deadlines=1000)
    rep, path, robot, backend, relay, _ = _relayed(
        fig54, tmp_path, robot_clock="realtime", limits=limits, backend_kw=dict(timeout=1.0),
        robot_kw=dict(watchdog=1.0), duration=1.0,        # (it stops at about 0.3 s)
        schedule=[Impairment("drop", AT, 0.5, direction="to_controller")])
    assert relay.counts["to_controller"]["dropped"] > 0, rep.fault
    _stale_stop(rep, path, limits)


def test_scattered_losses_in_real_time_are_tolerated_and_counted(fig54, tmp_path):
    # (the watchdogs of both ends generous: a loaded machine's pauses are not the test)
    limits = SafetyLimits(torque=0.6, force=50.0, stale_cycles=20, missed_deadlines=1000)
    rep, path, robot, backend, relay, _ = _relayed(
        fig54, tmp_path, robot_clock="realtime", limits=limits, drop=0.05, seed=1,
        direction="to_controller", duration=REALTIME, backend_kw=dict(timeout=1.0),
        robot_kw=dict(watchdog=1.0))
    assert rep.completed, rep.fault
    assert relay.counts["to_controller"]["dropped"] > 0
    assert rep.counts["stale"] >= 1 and rep.counts["dropouts"] >= 1
    _every_row(rep, path)


def test_duplicated_packets_change_nothing_under_a_locked_clock(fig54, clean, tmp_path):
    ref_joint, ref_log = clean
    rep, path, robot, backend, relay, joint = _relayed(fig54, tmp_path, duplicate=1.0)
    assert rep.completed
    _same_log(_every_row(rep, path), ref_log)
    np.testing.assert_array_equal(joint.states, ref_joint.states)   # each command applied once
    assert robot.counts["duplicate"] >= rep.cycles        # the copies, counted and dropped
    assert backend.counts["old"] + backend.counts["duplicate"] >= rep.cycles


class Watched(UdpBackend):
    """A UdpBackend recording the robot time of every fresh state it reads."""

    def __init__(self, *a, **kw):
        super().__init__(*a, **kw)
        self.times = []

    def read(self, m):
        fresh = super().read(m)
        if fresh:
            self.times.append(self.robot_time)
        return fresh


def test_reordered_and_duplicated_states_never_go_back_in_time(fig54, tmp_path):
    # (this test is about order, not staleness: the stale watchdog is generous here)
    limits = SafetyLimits(torque=0.6, force=50.0, stale_cycles=50, missed_deadlines=1000)
    joint = Joint(fig54)
    path = tmp_path / "reordered.fklog"
    with RobotServer(joint, clock="realtime", watchdog=1.0) as robot, \
            LossyRelay(robot.address, reorder=0.3, duplicate=0.2, hold_s=2 * Ts, seed=4,
                       direction="to_controller") as relay:
        backend = Watched(f"udp://{relay.address[0]}:{relay.address[1]}", clock="realtime",
                          timeout=1.0)
        rep = _run(fig54, backend, path, clock="realtime", limits=limits, duration=REALTIME)
    assert relay.counts["to_controller"]["reordered"] > 0
    assert relay.counts["to_controller"]["duplicated"] > 0
    assert rep.completed, rep.fault
    assert np.all(np.diff(backend.times) > 0)            # every state read is newer
    assert backend.counts["old"] + backend.counts["duplicate"] > 0
    _every_row(rep, path)


def test_junk_on_the_line_is_counted_and_dropped_at_both_ends(fig54, clean, tmp_path):
    # a malformed datagram ahead of every packet, both ways: nothing moves, nothing changes
    ref_joint, ref_log = clean
    rep, path, robot, backend, relay, joint = _relayed(fig54, tmp_path, junk=1.0, seed=2,
                                                       settle=True)
    assert rep.completed
    _same_log(_every_row(rep, path), ref_log)
    np.testing.assert_array_equal(joint.states, ref_joint.states)   # the robot moved the same
    counts = relay.counts
    assert robot.counts["malformed"] == counts["to_robot"]["junk"] > rep.cycles
    # the controller read a junk datagram ahead of every packet and dropped each (the answer
    # to the loop's last zero, after the run, it no longer reads)
    assert 2 * backend.counts["malformed"] == backend.counts["received"]
    assert counts["to_controller"]["junk"] >= backend.counts["malformed"] > rep.cycles


def test_a_corrupted_command_moves_nothing(fig54, tmp_path):
    # the command of cycle 40 arrives malformed: the robot drops it and does not advance;
    # the locked controller, unanswered, stops and says why
    rep, path, robot, backend, relay, joint = _relayed(
        fig54, tmp_path, backend_kw=dict(timeout=0.05),
        schedule=[Impairment("corrupt", AT_K, 1, clock="cycle", direction="to_robot")])
    # (the loop's zero on stopping answers the same state: spoilt too)
    assert relay.counts["to_robot"]["corrupted"] == robot.counts["malformed"] >= 1
    assert rep.fault.kind == "robot lost" and rep.fault.cycle == AT_K + 1
    assert "no answer to command 41" in rep.fault.message
    # the joint got the 40 commands before, not the spoilt one (nor the spoilt zero after it),
    # and it was stopped by the loop's BYE
    assert joint.torques == rep.torque[:AT_K].tolist() and joint.stopped
    _every_row(rep, path)


# --- a killed robot, a killed controller -------------------------------------------------------

class KillsTheRobot(UdpBackend):
    """A UdpBackend that, at cycle ``at``, closes the robot server under the run (no BYE)."""

    def __init__(self, robot, at, **kw):
        super().__init__(robot.url, **kw)
        self.robot, self.at, self.cycle = robot, at, 0

    def write(self, torque):
        if self.cycle == self.at:
            self.robot.close()
        self.cycle += 1
        super().write(torque)


@pytest.mark.parametrize("clock", ["locked", "realtime"])
def test_a_killed_robot_stops_the_controller_with_its_reason(fig54, tmp_path, clock):
    path = tmp_path / "killed.fklog"
    joint = Joint(fig54)
    limits = SafetyLimits(torque=0.6, force=50.0, stale_cycles=20, missed_deadlines=1000)
    with RobotServer(joint, clock=clock, watchdog=1.0) as robot:
        backend = KillsTheRobot(robot, AT_K, clock=clock, timeout=1.0)
        rep = _run(fig54, backend, path, limits=limits,
                   clock=LOOP_LOCKED if clock == "locked" else "realtime")
    assert rep.fault.kind == "robot lost"
    assert "nothing listens there any more" in rep.fault.message
    if clock == "locked":
        assert rep.fault.cycle == AT_K + 1               # the first read after the kill
    else:
        assert AT_K < rep.fault.cycle <= AT_K + 4
    _every_row(rep, path)


class DiesAt(UdpBackend):
    """A controller that goes silent at cycle ``at``: no more commands, no BYE."""

    def __init__(self, url, at, **kw):
        super().__init__(url, **kw)
        self.at, self.cycle, self.last_sent = at, 0, None

    def write(self, torque):
        if self.cycle < self.at:
            super().write(torque)
            self.last_sent = time.perf_counter()
        self.cycle += 1

    def stop(self):
        self._close()                                    # dead: no BYE


def test_a_silent_controller_makes_the_robot_brake_within_its_watchdog(fig54, tmp_path):
    watchdog = 20 * Ts
    joint = Joint(fig54)
    path = tmp_path / "silent.fklog"
    limits = SafetyLimits(torque=0.6, force=50.0, stale_cycles=1000, missed_deadlines=1000)
    with RobotServer(joint, clock="realtime", watchdog=watchdog) as robot:
        backend = DiesAt(robot.url, AT_K, clock="realtime", timeout=1.0)
        rep = _run(fig54, backend, path, clock="realtime", limits=limits)
        braked = [e for e in robot.events if e["event"] == "watchdog"]
        status, reason = robot.status, robot.reason
    # the robot: braked once, saying why, within its watchdog time of the last command
    assert status is Status.WATCHDOG and len(braked) == 1
    assert "no valid command" in reason
    # zero torque from one period after the watchdog time on (the command's flight and the
    # robot's half-period phase within it), and for the rest of the run
    brake = next(i for i, w in enumerate(joint.walls) if w > backend.last_sent + watchdog + Ts)
    assert all(u == 0.0 for u in joint.torques[brake:])
    assert any(u != 0.0 for u in joint.torques[:brake])
    # the controller: its loop learns from the robot's STATE why it stopped
    assert rep.fault.kind == "robot stopped" and "watchdog" in rep.fault.message
    assert rep.fault.cycle > AT_K
    _every_row(rep, path)


def test_a_silent_controller_leaves_a_locked_robot_braked(fig54, tmp_path):
    joint = Joint(fig54)
    # (a watchdog of 0.3 s: longer than a loaded machine's pauses between two commands)
    with RobotServer(joint, clock="locked", watchdog=0.3) as robot:
        backend = DiesAt(robot.url, AT_K, clock="locked", timeout=0.1)
        rep = _run(fig54, backend, tmp_path / "silent.fklog")
        deadline = time.monotonic() + 2.0
        while robot.status is Status.OK and time.monotonic() < deadline:
            time.sleep(0.01)
        assert robot.status is Status.WATCHDOG and "no valid command" in robot.reason
    assert rep.fault.kind in ("robot lost", "robot stopped")
    assert len(joint.torques) == AT_K                    # not one period more


# --- forcekit robot-sim --fault ------------------------------------------------------------------

def test_robot_sim_injects_the_faults_of_its_command_line(fig54, tmp_path, capsys):
    # the command itself, in a thread (its address read from its first line on stderr)
    import json
    import threading

    import typer

    from forcekit.cli._robot import robot_sim_command

    exits = []

    def serve():
        try:
            robot_sim_command("fig5.4", port=0, clock="locked", as_json=True,
                              fault=["overload@0.2:120", "spike@0.3:0.5"])
        except typer.Exit as exc:
            exits.append(exc.exit_code)

    thread = threading.Thread(target=serve, daemon=True)
    thread.start()
    err, out, deadline = "", "", time.monotonic() + 30
    while "listening on udp://" not in err and time.monotonic() < deadline and thread.is_alive():
        time.sleep(0.01)
        captured = capsys.readouterr()
        err, out = err + captured.err, out + captured.out
    url = err.split("listening on ", 1)[1].split()[0]
    path = tmp_path / "cli.fklog"
    rep = _run(fig54, UdpBackend(url, clock="locked"), path)
    thread.join(5.0)
    assert not thread.is_alive() and exits == [0]        # the run ended (the controller's BYE)
    out += capsys.readouterr().out
    doc = json.loads(out)
    assert [f["kind"] for f in doc["faults"]] == ["overload", "spike"]
    assert doc["faults"][0]["value"] == 120.0
    assert rep.fault.kind == "force limit" and rep.fault.cycle == AT_K
    assert rep.force[-1] == 120.0
    _every_row(rep, path)


@pytest.mark.parametrize("spec, named", [("boom@1", "'boom'"), ("spike@1", "needs its value"),
                                         ("nan@later", "'later'")])
def test_robot_sim_refuses_a_bad_fault_spelling(spec, named):
    from typer.testing import CliRunner

    from forcekit.cli import app

    r = CliRunner().invoke(app, ["robot-sim", "fig5.4", "--clock", "locked", "--fault", spec])
    assert r.exit_code == 2, r.output
    assert repr(spec) in r.stderr and named in r.stderr and "listening" not in r.output
