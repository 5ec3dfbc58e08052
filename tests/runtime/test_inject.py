"""Sensor faults injected through SensorFaults: each is caught by the supervisor at the
cycle it becomes detectable, the loop stops there, and the flight log keeps every row."""

from __future__ import annotations

import math

import numpy as np
import pytest

from forcekit import ParameterError
from forcekit.control import Independent
from forcekit.runtime import (FAULT_CODES, InjectedFault, JointGroup, SafetyLimits, SensorFaults,
                              SimulatedJoint, parse_fault, parse_faults, read_log, run_loop)
from forcekit.studies import load_scenario

DURATION = 0.5            # 100 cycles of fig5.4's 5 ms
AT = 0.2                  # every fault starts at cycle 40
AT_K = 40


@pytest.fixture(scope="module")
def fig54():
    sc = load_scenario("fig5.4")
    return sc, sc.runs[0]


def _joint(fig54):
    sc, spec = fig54
    return SimulatedJoint(sc.model, **sc.world(spec))


def _run(fig54, backend, limits=None, log=None, duration=DURATION):
    _, spec = fig54
    return run_loop(spec.controller, backend, duration=duration, reference=spec.reference,
                    limits=limits, log=log, clock="simulated")


class Spy(SensorFaults):
    """SensorFaults recording the torques written to the joint after the wrapper."""

    def __init__(self, backend, faults):
        super().__init__(backend, faults)
        self.torques = []

    def write(self, torque):
        self.torques.append(float(torque))
        super().write(torque)


# --- the grammar ----------------------------------------------------------------------------

@pytest.mark.parametrize("text, expected", [
    ("nan@2.0", InjectedFault("nan", 2.0)),
    ("nan@2:force", InjectedFault("nan", 2.0, channel="force")),
    ("spike@1.5:0.5", InjectedFault("spike", 1.5, value=0.5)),
    ("spike@1.5:-0.25/20ms", InjectedFault("spike", 1.5, 0.02, value=-0.25)),
    ("dropout@1s/50ms", InjectedFault("dropout", 1.0, 0.05)),
    ("overload@0.8:120", InjectedFault("overload", 0.8, value=120.0)),
    ("stuck@0.1#1", InjectedFault("stuck", 0.1, joint=1)),
    (" stuck@250ms ", InjectedFault("stuck", 0.25)),
])
def test_the_cli_spelling_parses(text, expected):
    assert parse_fault(text) == expected


def test_defaults_of_the_duration():
    assert parse_fault("spike@1:0.5").duration_s == 0.0          # one sample
    assert math.isinf(parse_fault("dropout@1").duration_s)        # the rest of the run
    assert InjectedFault("spike", 1.0, value=0.5).cycles(0.005) == (200, 201)
    assert InjectedFault("dropout", 1.0, 0.05).cycles(0.005) == (200, 210)
    assert InjectedFault("nan", 1.0).cycles(0.005) == (200, math.inf)
    assert parse_faults(["nan@1", "stuck@2"]) == (InjectedFault("nan", 1.0), InjectedFault("stuck", 2.0))


@pytest.mark.parametrize("text, named", [
    ("nan", "'nan'"),                           # no time
    ("boom@1", "'boom'"),                       # unknown kind
    ("nan@soon", "'soon'"),                     # not a time
    ("nan@-1", "'-1'"),                         # negative time
    ("spike@1", "needs its value"),             # a spike without its jump
    ("spike@1:big", "'big'"),
    ("overload@1:inf", "'inf'"),
    ("nan@1:torque", "'torque'"),               # not a channel
    ("dropout@1:3", "takes no value"),
    ("stuck@1/later", "'later'"),
    ("stuck@1#x", "'x'"),
])
def test_bad_spellings_name_the_bad_text(text, named):
    with pytest.raises(ParameterError, match="fault") as info:
        parse_fault(text)
    assert repr(text) in str(info.value) and named in str(info.value)


def test_bad_faults_and_backends_are_refused(fig54):
    with pytest.raises(ParameterError, match="kind"):
        InjectedFault("melt", 1.0)
    with pytest.raises(ParameterError, match="at_s"):
        InjectedFault("nan", math.nan)
    with pytest.raises(ParameterError, match="value"):
        InjectedFault("overload", 1.0)
    with pytest.raises(ParameterError, match="joint 1 of a backend with 1 joint"):
        SensorFaults(_joint(fig54), ["nan@1#1"])
    with pytest.raises(ParameterError, match="RobotBackend"):
        SensorFaults(object(), [])


# --- through the loop -------------------------------------------------------------------------

def test_without_faults_the_wrapper_changes_nothing(fig54):
    bare = _joint(fig54)
    plain = _run(fig54, bare)
    wrapped = SensorFaults(_joint(fig54), [])
    rep = _run(fig54, wrapped)
    assert rep.completed and wrapped.cycle == plain.cycles + 1     # + the loop's zero at the end
    for name in ("t", "position", "force", "command", "torque"):
        np.testing.assert_array_equal(getattr(rep, name), getattr(plain, name))
    np.testing.assert_array_equal(wrapped.states, bare.states)     # the joint's own attributes


STALE = SafetyLimits().stale_cycles
STUCK = SafetyLimits(torque=0.6)


# (spelling, limits the fault needs to be detectable (None: the default watchdogs), fault kind,
#  the cycle it is detectable at, the log's dropout code at the first faulty cycle)
CASES = [
    # no fresh measurement: the stale watchdog tolerates stale_cycles, trips on the next
    ("dropout@0.2", None, "stale measurement", AT_K + STALE, 1),
    # a NaN reading counts as a stale one (held, then the same watchdog)
    ("nan@0.2", None, "stale measurement", AT_K + STALE, 2),
    ("nan@0.2:force", None, "stale measurement", AT_K + STALE, 2),
    # a 0.5 rad jump in one 5 ms sample is 100 rad/s: only a velocity limit sees it
    ("spike@0.2:0.5", SafetyLimits(velocity=30.0), "velocity limit", AT_K, 0),
    # a jump out of the position window
    ("spike@0.2:20", SafetyLimits(position=(-1.0, 12.0)), "position limit", AT_K, 0),
    # a force reading of 120 N: only a force limit sees it
    ("overload@0.2:120", SafetyLimits(force=50.0), "force limit", AT_K, 0),
]


@pytest.mark.parametrize("spec, limits, kind, cycle, code", CASES, ids=[c[0] for c in CASES])
def test_each_sensor_fault_stops_the_loop_at_its_detection(fig54, tmp_path, spec, limits, kind,
                                                          cycle, code):
    path = tmp_path / "run.fklog"
    joint = Spy(_joint(fig54), [spec])
    rep = _run(fig54, joint, limits=limits, log=path)
    assert rep.status == "protective stop" and rep.fault.kind == kind
    assert rep.fault.cycle == cycle                       # the very cycle it became detectable
    assert rep.dropout[AT_K] == code
    _stopped_there(joint, rep, path)


def test_a_stuck_encoder_is_caught_by_the_plausibility_check(fig54, tmp_path):
    # Detectable only with a torque limit (the stuck-torque threshold is 0.9 of it): the law,
    # seeing no motion, saturates, and stuck_cycles more motionless samples trip the check.
    path = tmp_path / "run.fklog"
    joint = Spy(_joint(fig54), ["stuck@0.2"])
    rep = _run(fig54, joint, limits=STUCK, log=path)
    assert rep.fault.kind == "encoder stuck"
    np.testing.assert_array_equal(rep.position[AT_K:], rep.position[AT_K - 1])   # frozen
    threshold = STUCK.stuck_torque_effective
    # the motionless streak starts at the last real sample, or later once the torque is high
    start = AT_K - 1 + int(np.argmax(np.abs(rep.torque[AT_K - 1:]) >= threshold))
    assert rep.fault.cycle == start + STUCK.stuck_cycles
    _stopped_there(joint, rep, path)


def _stopped_there(joint, rep, path):
    """Nothing after the detecting cycle moved the joint, and the log has every row."""
    k = rep.fault.cycle
    # one write per cycle before the fault, then only the loop's zero (and none after stop)
    assert len(joint.torques) == k + 1 and joint.torques[-1] == 0.0
    assert rep.cycles == k                          # the detecting cycle wrote nothing
    assert joint.backend.stopped
    log = read_log(path)
    assert log.complete
    np.testing.assert_array_equal(log.columns["cycle"], np.arange(k + 1))
    np.testing.assert_array_equal(log.columns["position"], rep.position)
    np.testing.assert_array_equal(log.columns["force"], rep.force)
    np.testing.assert_array_equal(log.columns["fault"][:k], 0)
    assert FAULT_CODES[int(log.columns["fault"][k])] == rep.fault.kind
    faults = [e for e in log.events if e["event"] == "fault"]
    assert len(faults) == 1 and faults[0]["fault"]["kind"] == rep.fault.kind
    assert faults[0]["fault"]["cycle"] == k


def test_a_short_dropout_is_tolerated_and_counted(fig54):
    # stale_cycles samples missing (15 ms) is within the watchdog: counted, not a stop
    rep = _run(fig54, SensorFaults(_joint(fig54), [f"dropout@0.2/{STALE * 5}ms"]))
    assert rep.completed and rep.counts["stale"] == STALE and rep.counts["dropouts"] == 1
    np.testing.assert_array_equal(np.flatnonzero(rep.dropout), np.arange(AT_K, AT_K + STALE))
    # one sample more is a stop
    rep = _run(fig54, SensorFaults(_joint(fig54), [f"dropout@0.2/{(STALE + 1) * 5}ms"]))
    assert rep.fault.kind == "stale measurement" and rep.fault.cycle == AT_K + STALE


def test_a_one_sample_spike_without_limits_passes_unseen(fig54):
    # what the supervisor cannot see today: without a velocity limit the spike is a bump
    joint = SensorFaults(_joint(fig54), ["spike@0.2:0.5"])
    rep = _run(fig54, joint)
    plain = _run(fig54, _joint(fig54))
    assert rep.completed and joint.injected == {0: 1}
    assert rep.position[AT_K] == pytest.approx(plain.position[AT_K] + 0.5, abs=1e-12)
    np.testing.assert_array_equal(rep.position[:AT_K], plain.position[:AT_K])


def test_faults_act_on_their_joint_of_several(fig54):
    sc, spec = fig54
    joints = SensorFaults(JointGroup([_joint(fig54), _joint(fig54)]), ["overload@0.2:120#1"])
    rep = run_loop(Independent([spec.controller, spec.controller]), joints, duration=DURATION,
                   reference=spec.reference, limits=SafetyLimits(force=50.0), clock="simulated")
    assert rep.fault.kind == "force limit" and rep.fault.joint == 1 and rep.fault.cycle == AT_K
    assert rep.force[AT_K, 1] == 120.0 and rep.force[AT_K, 0] != 120.0
