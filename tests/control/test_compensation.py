"""Friction compensation around a law: Coulomb feedforward with a deadband, plus viscous."""

import dataclasses

import numpy as np
import pytest

from forcekit._core.errors import ParameterError
from forcekit.control import Compensated, FrictionCompensation, ImpedanceController
from forcekit.models import JointFriction
from forcekit.simulation import simulate
from forcekit.studies import load_scenario


def test_feedforward_torque():
    f = FrictionCompensation(coulomb=0.1, viscous=0.01, deadband=0.5)
    assert f.torque(0.4) == pytest.approx(0.004)              # inside the deadband: viscous only
    assert f.torque(2.0) == pytest.approx(0.1 + 0.02)
    assert f.torque(-2.0) == pytest.approx(-0.1 - 0.02)
    with pytest.raises(ParameterError, match="deadband"):
        FrictionCompensation(coulomb=0.1, deadband=0.0)
    with pytest.raises(ParameterError, match="coulomb"):
        FrictionCompensation(coulomb=-0.1)


def test_velocity_source_and_added_torque():
    law = ImpedanceController(K=40, D=1, Kc=0.02, Ts=0.005)
    wrapped = Compensated(law, friction=FrictionCompensation(coulomb=0.1, deadband=0.5))
    assert wrapped.velocity_source == "derivative"
    s0, s1 = law.initial_state(0.0, 0.0), wrapped.initial_state(0.0, 0.0)
    added = []
    for n in range(60):                                      # the motor moving at +10 rad/s
        m = np.array([n * 0.005, 0.05 * n, 0.0, 0.0] + [np.nan] * 4)
        added.append(wrapped.step(s1, m.copy()) - law.step(s0, m.copy()))
    assert added[0] == 0.0 and added[-1] == pytest.approx(0.1)   # off at rest, Fc once moving


@pytest.fixture(scope="module")
def push():
    sc = load_scenario("fig6.7")
    spec = sc.runs[0]
    return dataclasses.replace(spec.world, friction=JointFriction(coulomb=0.1, static=0.3)), spec


def test_observer_law_reads_its_velocity_estimate(push):
    _, spec = push
    assert Compensated(spec.controller, friction=FrictionCompensation(0.1)).velocity_source == "observer"


def test_coulomb_feedforward_reduces_the_stick_offset_of_fig6_7(push):
    world, spec = push
    plain = simulate(world, spec.controller, duration=spec.duration, reference=spec.reference)
    law = Compensated(spec.controller, friction=FrictionCompensation(coulomb=0.1))
    comp = simulate(world, law, duration=spec.duration, reference=spec.reference, engine="python")
    before, after = abs(plain.x[-1, 2]), abs(comp.x[-1, 2])
    assert before > 1.0                                      # friction keeps the arm away (friction-7.2)
    assert after < 0.5 * before, (before, after)
