"""Run-time parameters: a channel from another thread, schedules, bumpless ramps, the log's events."""

from __future__ import annotations

import math
import threading
import time

import numpy as np
import pytest

from forcekit import ParameterError
from forcekit.control import (ImpedanceController, ObserverImpedanceController, butterworth_observer,
                              lqr_design)
from forcekit.models import ContactSpring, irb2000_joint1
from forcekit.runtime import (DEFAULT_RAMP_PERIODS, Change, ParameterChannel, SafetyLimits, Schedule,
                              SimulatedJoint, parse_change, read_log, run_loop, run_time_parameters)

PUSH = 50.0          # N, the constant push of Figs 6.4-6.7
Ts = 0.005


def _law(**kw):
    # the impedance law of Fig 5.4 with a shorter integral time (a run settles in seconds) and
    # room in the torque limit for an unramped step of K to show its whole jump
    return ImpedanceController(K=5.0, D=1.0, Kc=0.02, Ti=0.5, torque_limit=2.0, **kw)


def _pushed():
    return SimulatedJoint(irb2000_joint1(), contact=ContactSpring(k=5.0, lever_arm=0.006),
                          external_force=PUSH)


def _at(rep, t):
    return int(np.searchsorted(rep.t, t - 1e-9))


def _events(path, prefix="parameter"):
    return [e for e in read_log(path).events if e["event"].startswith(prefix)]


class MidCycle(SimulatedJoint):
    """A joint whose write() at one cycle runs ``action`` in another thread and waits for it:
    a change that arrives in the middle of a cycle (after its step, while its torque is written)."""

    def __init__(self, cycle, action, **kw):
        super().__init__(irb2000_joint1(), **kw)
        self.cycle, self.action, self.writes, self.errors = cycle, action, 0, []

    def write(self, torque):
        super().write(torque)
        if self.writes == self.cycle:
            def run():
                try:
                    self.action()
                except ParameterError as exc:
                    self.errors.append(exc)
            thread = threading.Thread(target=run)
            thread.start()
            thread.join(timeout=10)
            assert not thread.is_alive()
        self.writes += 1


# --- the grammar and the schedule file ------------------------------------------------------

def test_set_grammar():
    assert parse_change("K=60@2.0s") == Change("K", 60.0, 2.0, None, "--set 'K=60@2.0s'")
    c = parse_change(" reference = 9.5 @ 3 ~ 0.5s ")
    assert (c.name, c.value, c.time, c.ramp_s) == ("reference", 9.5, 3.0, 0.5)
    assert parse_change("Ti=inf@1s").value == math.inf
    assert parse_change(parse_change("K=60@2s~0.25").text).ramp_s == 0.25
    s = Schedule.parse(["K=5@4s", "K=60@2s", "D=2@2s"])
    assert [(c.name, c.time) for c in s.changes] == [("K", 2.0), ("D", 2.0), ("K", 4.0)]


@pytest.mark.parametrize("text", ["K60@2", "K=60", "K=@2", "K=60@", "K=60@2~", "K=abc@2s",
                                  "1K=60@2", "K=60@2s~-1", "K=60@nan", "K=60@2@3"])
def test_malformed_set_text_is_refused_naming_it(text):
    with pytest.raises(ParameterError) as err:
        parse_change(text)
    assert repr(text) in str(err.value)


def test_schedule_file(tmp_path):
    path = tmp_path / "plan.csv"
    path.write_text("# a plan\n\ntime_s,name,value,ramp_s\n2.0,K,60,0.5\n4,reference,9.5,\n")
    s = Schedule.read(path)
    assert [(c.name, c.value, c.time, c.ramp_s) for c in s.changes] == [
        ("K", 60.0, 2.0, 0.5), ("reference", 9.5, 4.0, None)]
    assert "line 4" in s.changes[0].source


@pytest.mark.parametrize("body, line, words", [
    ("time,name,value\n1,K,2\n", 1, "expected the header"),
    ("time_s,name,value\n1,K,2\n2,K\n", 3, "expected 3 fields"),
    ("time_s,name,value\n\n# note\n1,K,x\n", 4, "value = 'x'"),
    ("time_s,name,value,ramp_s\n1,K,2,-0.5\n", 2, "ramp"),
    ('time_s,name,value\n1,"K,2\n', 2, "time_s"),
])
def test_a_schedule_file_that_does_not_parse_names_the_line(tmp_path, body, line, words):
    path = tmp_path / "plan.csv"
    path.write_text(body)
    with pytest.raises(ParameterError) as err:
        Schedule.read(path)
    assert f"line {line}" in str(err.value) and words in str(err.value)


def test_schedule_check_names_the_tunables_the_range_and_the_run():
    tunables = run_time_parameters(_law(), SafetyLimits(position=(-20.0, 20.0)))
    assert set(tunables) == {"K", "D", "Kc", "Ti", "reference"}
    with pytest.raises(ParameterError, match=r"no run-time parameter 'Q'.*K \(N/rad\).*reference \(rad\)"):
        Schedule.parse("Q=1@1s").check(tunables, 5.0)
    with pytest.raises(ParameterError, match=r"K = -1.0: outside its safe range 0 < K < inf N/rad"):
        Schedule.parse("K=-1@1s").check(tunables, 5.0)
    with pytest.raises(ParameterError, match=r"-20 < reference < 20 rad"):
        Schedule.parse("reference=25@1s").check(tunables, 5.0)
    with pytest.raises(ParameterError, match=r"time 6 s is outside the run.*<= 4.995 s"):
        Schedule.parse("K=6@6s").check(tunables, 5.0, Ts=Ts)


def test_bad_schedule_refused_before_the_backend_starts(tmp_path):
    joint = _pushed()
    log = tmp_path / "never.fklog"
    for text in ("Q=1@1s", "K=0@1s", "K=6@9s"):
        with pytest.raises(ParameterError):
            run_loop(_law(), joint, duration=2.0, clock="simulated", log=log,
                     parameters=Schedule.parse(text))
    assert joint._run is None and not log.exists()           # nothing started, nothing written


# --- the changed K changes the stiffness; the ramp is bumpless -------------------------------

@pytest.fixture(scope="module")
def push_runs(tmp_path_factory):
    folder = tmp_path_factory.mktemp("push")
    runs = {}
    for ramp in (0.0, 0.5):
        path = folder / f"ramp{ramp}.fklog"
        runs[ramp] = (run_loop(_law(), _pushed(), duration=12.0, clock="simulated", log=path,
                               parameters=Schedule.parse(f"K=10@6s~{ramp}s")), path)
    return runs


def test_changed_K_really_changes_the_stiffness(push_runs):
    rep, _ = push_runs[0.5]
    assert rep.completed
    # a constant 50 N push: the PI impedance loop rests at x1 = xr - F/K, before and after
    before, after = rep.position[_at(rep, 5.9)], rep.position[_at(rep, 11.9)]
    assert before == pytest.approx(-PUSH / 5.0, rel=1e-3)
    assert after == pytest.approx(-PUSH / 10.0, rel=1e-3)


def test_the_ramp_is_bumpless(push_runs):
    step, _ = push_runs[0.0]
    ramped, _ = push_runs[0.5]
    k = _at(step, 6.0)
    u_step, u = step.command, ramped.command
    np.testing.assert_array_equal(u_step[:k], u[:k])             # nothing changes before the change
    jump = abs(u_step[k] - u_step[k - 1])                          # the change unramped: one jump
    assert jump > 0.5
    cycles = round(0.5 / Ts)
    rest = np.abs(np.diff(u[k - 200:k])).max()                     # how the command moved before
    per_cycle = np.abs(np.diff(u[k - 1:k + cycles + 1])).max()
    assert per_cycle <= 1.05 * jump / cycles + rest               # the jump spread over the ramp
    assert per_cycle < jump / 50


def test_every_change_is_in_the_log(push_runs):
    rep, path = push_runs[0.5]
    events = _events(path)
    assert [e["event"] for e in events] == ["parameter requested", "parameter started",
                                            "parameter finished"]
    k = _at(rep, 6.0)
    requested, started, finished = events
    assert requested["cycle"] == started["cycle"] == k and started["t"] == pytest.approx(6.0)
    assert (started["name"], started["old"], started["new"], started["cycles"]) == ("K", 5.0, 10.0, 100)
    assert finished["cycle"] == k + 99 and finished["new"] == 10.0
    assert read_log(path).meta["parameters"]["schedule"] == ["K=10@6s~0.5s"]


def test_default_ramp_and_the_reference_level(tmp_path):
    path = tmp_path / "ref.fklog"
    rep = run_loop(_law(), _pushed(), duration=2.0, clock="simulated", log=path, reference=0.0,
                   parameters=Schedule.parse(["reference=-2@1s~0.1s", "D=2@0.5s"]))
    k = _at(rep, 1.0)
    assert np.all(rep.reference[:k] == 0.0) and np.all(rep.reference[k + 19:] == -2.0)
    np.testing.assert_allclose(np.diff(rep.reference[k - 1:k + 20]), -0.1, rtol=1e-12)
    d = {e["name"]: e for e in _events(path) if e["event"] == "parameter started"}
    assert d["D"]["cycles"] == DEFAULT_RAMP_PERIODS and d["reference"]["cycles"] == 20


def test_a_change_during_a_ramp_continues_from_where_it_is(tmp_path):
    path = tmp_path / "merge.fklog"
    rep = run_loop(_law(), _pushed(), duration=2.0, clock="simulated", log=path,
                   parameters=Schedule.parse(["K=10@0.5s~0.5s", "D=3@0.6s~0.1s"]))
    assert rep.completed
    finished = [e for e in _events(path) if e["event"] == "parameter finished"]
    # the D change joined the K ramp, which it could not shorten: both end with it
    assert {e["name"] for e in finished} == {"K", "D"}
    assert {e["cycle"] for e in finished} == {_at(rep, 0.5) + 99}


# --- the channel --------------------------------------------------------------------------

def test_channel_from_another_thread_applies_at_the_next_cycle_boundary(tmp_path):
    base = run_loop(_law(), _pushed(), duration=1.0, clock="simulated")
    channel = ParameterChannel()
    path = tmp_path / "channel.fklog"
    joint = MidCycle(100, lambda: channel.set("K", 10.0, ramp_s=0.0),
                     contact=ContactSpring(k=5.0, lever_arm=0.006), external_force=PUSH)
    rep = run_loop(_law(), joint, duration=1.0, clock="simulated", log=path, parameters=channel)
    assert not joint.errors and not channel.running                # released at the end
    # set() returned in the middle of cycle 100 (its step done): cycle 101 is the first with the new K
    np.testing.assert_array_equal(rep.command[:101], base.command[:101])
    assert rep.command[101] != base.command[101]
    started = [e for e in _events(path) if e["event"] == "parameter started"]
    assert [(e["cycle"], e["name"], e["old"], e["new"]) for e in started] == [(101, "K", 5.0, 10.0)]


def test_channel_set_from_a_thread_while_the_realtime_loop_runs(tmp_path):
    channel = ParameterChannel()
    path = tmp_path / "realtime.fklog"
    done = threading.Event()

    def tune():
        deadline = time.monotonic() + 5.0
        while not channel.running and time.monotonic() < deadline:
            time.sleep(0.002)
        try:
            channel.set("K", 10.0, ramp_s=0.02)
        finally:
            done.set()

    thread = threading.Thread(target=tune, daemon=True)
    thread.start()
    try:
        rep = run_loop(_law(), _pushed(), duration=0.4, log=path, parameters=channel)
    finally:
        thread.join(timeout=5)
    assert done.is_set() and not thread.is_alive()
    assert rep.completed, rep.fault
    started = [e for e in _events(path) if e["event"] == "parameter started"]
    assert len(started) == 1 and started[0]["new"] == 10.0 and 0 <= started[0]["cycle"] < rep.cycles


def test_channel_refuses_a_bad_change_in_the_caller_s_thread_and_logs_it(tmp_path):
    channel = ParameterChannel()
    path = tmp_path / "refused.fklog"
    joint = MidCycle(20, lambda: channel.set("Q", 1.0),
                     contact=ContactSpring(k=5.0, lever_arm=0.006), external_force=PUSH)
    rep = run_loop(_law(), joint, duration=0.2, clock="simulated", log=path, parameters=channel)
    assert rep.completed and len(joint.errors) == 1
    assert "K (N/rad), D (N s/rad), Kc (Nm/N), Ti (s), reference (rad)" in str(joint.errors[0])
    refused = _events(path)
    assert [e["event"] for e in refused] == ["parameter refused"]
    assert refused[0]["cycle"] == 21 and refused[0]["name"] == "Q" and "Q" in refused[0]["reason"]


def test_a_change_set_before_the_run_starts_with_it():
    channel = ParameterChannel()
    channel.set("Kc", 0.04)                  # no run yet: checked when the run takes it
    channel.set("K", -3.0)
    rep = run_loop(_law(), _pushed(), duration=0.1, clock="simulated", parameters=channel)
    assert rep.completed and channel.tunable() == {}


def test_observer_law_change_redesigns_and_ramps(tmp_path):
    plant = irb2000_joint1()
    law = ObserverImpedanceController(lqr_design(plant, K=15, D=1), butterworth_observer(plant, 110),
                                      torque_limit=0.6)
    path = tmp_path / "observer.fklog"
    channel = ParameterChannel()
    rep = run_loop(law, _pushed(), duration=1.0, clock="simulated", log=path,
                   parameters=[Schedule.parse("K=30@0.5s~0.1s"), channel])
    assert rep.completed
    started = [e for e in _events(path) if e["event"] == "parameter started"][0]
    assert (started["old"], started["new"]) == (15.0, 30.0)
    target = law.with_parameters(K=30.0)
    np.testing.assert_allclose(target.feedback.L, lqr_design(plant, K=30, D=1).L, rtol=1e-12)
    k = _at(rep, 0.5)
    per_cycle = np.abs(np.diff(rep.command[k - 1:k + 21])).max()
    before = np.abs(np.diff(rep.command[k - 40:k])).max()
    assert per_cycle < before + 0.05


def test_one_run_per_channel_and_parameters_type():
    channel = ParameterChannel()
    with pytest.raises(ParameterError, match="expected a Schedule, a ParameterChannel"):
        run_loop(_law(), _pushed(), duration=0.1, clock="simulated", parameters=["K=6@0s"])
