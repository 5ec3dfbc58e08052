"""The loop over several joints: a group of independent backends, per-joint limits, named channels."""

from __future__ import annotations

import math

import numpy as np
import pytest

from forcekit import ParameterError
from forcekit.control import Command, ImpedanceController, Independent
from forcekit.models import ContactSpring, ForceSensor, PositionSensor, irb2000_joint1
from forcekit.runtime import (JointGroup, RobotBackend, SafetyLimits, SimulatedJoint, log_columns,
                              read_log, run_loop)
from forcekit.studies import load_scenario

DURATION = 3.0


def _impedance_joint():
    """Fig 5.4's impedance loop on the screen, with a rippled encoder and a noisy force sensor."""
    law = ImpedanceController(K=5.0, D=1.0, Kc=0.02, Ti=2.0, torque_limit=0.6)
    world = dict(contact=ContactSpring(k=5.0, lever_arm=0.006), surface=7.0,
                 position_sensor=PositionSensor(resolution=1e-4, ripple=((2, 3e-3, 0.0),)),
                 force_sensor=ForceSensor(noise_std=0.05, seed=3))
    return law, (lambda: SimulatedJoint(irb2000_joint1(), **world)), 10.0


def _force_joint():
    """Fig 6.9's observer-based direct force law on its screen, with its step reference (N)."""
    sc = load_scenario("fig6.9")
    spec = sc.runs[0]
    return spec.controller, (lambda: SimulatedJoint(sc.model, **sc.world(spec))), spec.reference


def test_two_independent_joints_equal_two_single_joint_runs_bit_for_bit(tmp_path):
    # the Done-when test of the many-joint spine: the loop over a backend made of two
    # independent simulated joints, stepping a two-joint law made of their one-joint laws,
    # equals the two single-joint runs to the last bit: positions, forces, torques, the log
    joints = (_impedance_joint(), _force_joint())
    torque_limits, force_limits = (0.45, 2.0), (60.0, 40.0)
    singles, backends = [], []
    for j, (law, make, ref) in enumerate(joints):
        backend = make()
        rep = run_loop(law, backend, duration=DURATION, reference=ref, clock="simulated",
                       limits=SafetyLimits(torque=torque_limits[j], force=force_limits[j]),
                       log=tmp_path / f"joint{j}.fklog")
        assert rep.completed
        singles.append((rep, backend, read_log(rep.log)))
    group = JointGroup([make() for _, make, _ in joints])
    law = Independent([law for law, _, _ in joints])
    rep = run_loop(law, group, duration=DURATION, reference=[ref for _, _, ref in joints],
                   clock="simulated", limits=SafetyLimits(torque=torque_limits, force=force_limits),
                   log=tmp_path / "group.fklog")
    assert rep.completed and rep.n_joints == 2
    assert rep.position.shape == (singles[0][0].t.size, 2)
    log = read_log(rep.log)
    assert [name for name, _ in log_columns(2)] == list(log.columns)
    assert log.units["reference[0]"] == "rad" and log.units["reference[1]"] == "N"
    for j, (single, backend, single_log) in enumerate(singles):
        np.testing.assert_array_equal(rep.t, single.t)
        for channel in ("position", "force", "reference", "command", "torque"):
            np.testing.assert_array_equal(getattr(rep, channel)[:, j], getattr(single, channel))
            np.testing.assert_array_equal(log.columns[f"{channel}[{j}]"], single_log.columns[channel])
        np.testing.assert_array_equal(group.members[j].states, backend.states)
        for name in ("cycle", "t", "dropout", "fault"):
            np.testing.assert_array_equal(log.columns[name], single_log.columns[name])
    # the per-joint torque limit was in force: joint 0 saturates at its own 0.45 Nm
    assert np.max(np.abs(rep.torque[:, 0])) == pytest.approx(0.45)
    assert np.max(np.abs(rep.command[:, 0])) > 0.45


class _Spy(RobotBackend):
    """A joint held at rest that records every write and the stop."""

    def __init__(self, force: float) -> None:
        self.force, self.writes, self.stopped = force, [], False

    def start(self, Ts, n_cycles):
        pass

    def read(self, m):
        m[1], m[2] = 0.0, self.force
        return True

    def write(self, torque):
        self.writes.append(torque)

    def stop(self):
        self.stopped = True


def test_a_fault_of_one_joint_stops_every_joint_with_zero_torque():
    law = ImpedanceController(K=5.0, D=1.0, Kc=0.02, Ti=2.0)
    spies = [_Spy(0.0), _Spy(3.0)]
    rep = run_loop(Independent([law, law]), JointGroup(spies), duration=0.1, reference=1.0,
                   clock="simulated", limits=SafetyLimits(force=(10.0, 2.0)))
    assert rep.status == "protective stop" and rep.fault.kind == "force limit"
    assert rep.fault.joint == 1 and rep.fault.message.startswith("joint 1: measured force 3 N")
    assert rep.fault.to_dict()["joint"] == 1
    for spy in spies:
        assert spy.writes == [0.0] and spy.stopped       # zero to every joint, then stop()


def test_the_law_and_the_backend_must_agree_on_the_joints():
    law = ImpedanceController(K=5.0, D=1.0, Kc=0.02, Ti=2.0)
    with pytest.raises(ParameterError, match="drives 1 joint.* backend has 2"):
        run_loop(law, JointGroup([_Spy(0.0), _Spy(0.0)]), duration=0.1, clock="simulated")
    with pytest.raises(ParameterError, match="torque = .*3 values; expected one number for every joint or 2"):
        run_loop(Independent([law, law]), JointGroup([_Spy(0.0), _Spy(0.0)]), duration=0.1,
                 clock="simulated", limits=SafetyLimits(torque=(1.0, 1.0, 1.0)))


class _Returns:
    """A two-joint law returning whatever it is given (a Command, a wrong count, NaN)."""

    Ts, n_joints = 0.01, 2

    def __init__(self, u):
        self.u = u

    def initial_state(self, q0, r0):
        assert q0.shape == (2,) and r0.shape == (2,)
        return np.zeros(1)

    def step(self, state, m):
        return self.u


def test_a_law_may_return_a_command_and_a_wrong_one_is_a_fault():
    spies = [_Spy(0.0), _Spy(0.0)]
    rep = run_loop(_Returns(Command([0.1, -0.2])), JointGroup(spies), duration=0.03,
                   clock="simulated", limits=SafetyLimits(torque=(1.0, 0.15)))
    assert rep.completed
    np.testing.assert_array_equal(rep.torque[:-1], [[0.1, -0.15]] * 3)   # joint 1 saturated
    assert spies[0].writes[:3] == [0.1] * 3 and spies[1].writes[:3] == [-0.15] * 3
    rep = run_loop(_Returns([0.1, 0.2, 0.3]), JointGroup([_Spy(0.0), _Spy(0.0)]), duration=0.03,
                   clock="simulated")
    assert rep.fault.kind == "controller error" and "returned 3 torque(s)" in rep.fault.message
    rep = run_loop(_Returns([0.1, math.nan]), JointGroup([_Spy(0.0), _Spy(0.0)]), duration=0.03,
                   clock="simulated")
    assert rep.fault.kind == "invalid command" and rep.fault.joint == 1


def test_a_group_refuses_what_is_not_a_backend():
    with pytest.raises(ParameterError, match="members\\[1\\]"):
        JointGroup([_Spy(0.0), object()])
    spy = _Spy(0.0)
    with pytest.raises(ParameterError, match="appears twice"):
        JointGroup([spy, spy])
    with pytest.raises(ParameterError, match="expected \\(2,\\)"):
        JointGroup([_Spy(0.0), _Spy(0.0)]).write([1.0, 2.0, 3.0])


def test_limits_are_one_number_for_every_joint_or_one_per_joint():
    lim = SafetyLimits(torque=(1.0, 2.0), force=5.0, position=((-1.0, 1.0), (-2.0, 2.0)),
                       velocity=(3.0, math.inf))
    assert lim.joint(1, 2) == {"torque": 2.0, "torque_rate": math.inf, "force": 5.0,
                               "position": (-2.0, 2.0), "velocity": math.inf, "stuck_torque": 1.8}
    assert lim.stuck_torque_effective == (0.9, 1.8)
    d = lim.to_dict()
    assert d["torque"] == [1.0, 2.0] and d["position"] == [[-1.0, 1.0], [-2.0, 2.0]]
    assert d["velocity"] == [3.0, None] and d["force"] == 5.0
    with pytest.raises(ParameterError, match=r"SafetyLimits.torque\[1\] = -1"):
        SafetyLimits(torque=(1.0, -1.0))
    with pytest.raises(ParameterError,
                       match=r"SafetyLimits.position\[0\] = \(1.0, -1.0\): expected low < high"):
        SafetyLimits(position=((1.0, -1.0), (0.0, 1.0)))
    with pytest.raises(ParameterError, match="expected a number or one per joint"):
        SafetyLimits(force=())


def test_a_position_window_per_joint_stops_the_joint_outside_its_own():
    law = ImpedanceController(K=5.0, D=1.0, Kc=0.02, Ti=2.0)
    spies = [_Spy(0.0), _Spy(0.0)]
    # both joints at 0 rad: joint 0's window holds it, joint 1's does not
    rep = run_loop(Independent([law, law]), JointGroup(spies), duration=0.1, clock="simulated",
                   limits=SafetyLimits(position=((-1.0, 1.0), (0.5, 1.0))))
    assert rep.fault.kind == "position limit" and rep.fault.joint == 1 and rep.fault.limit == 0.5
