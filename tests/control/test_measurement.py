"""The signals a law reads and writes: Measurement, Wrench, Command, and the Independent law."""

from __future__ import annotations

import math

import numpy as np
import pytest

from forcekit import ParameterError
from forcekit.control import (Command, DirectForceController, ImpedanceController, Independent,
                              Measurement, SignalLayout, Wrench)
from forcekit.control._measurement import M_F, M_Q, M_R, M_SIZE, M_T, M_X


def test_the_one_joint_constants_are_the_layout_of_one_joint():
    one = SignalLayout(1)
    assert (M_T, M_Q, M_F, M_R, M_X, M_SIZE) == (one.time, one.position.start, one.force.start,
                                                 one.reference.start, one.true_state.start, one.size)


def test_the_one_joint_spelling_is_unchanged():
    m = Measurement(0.25, 1.5, 2.0, 3.0, (1.0, 2.0, 3.0, 4.0))
    assert m.position == 1.5 and isinstance(m.position, float) and m.true_state == (1.0, 2.0, 3.0, 4.0)
    assert m.n_joints == 1 and m.layout == SignalLayout(1)
    np.testing.assert_array_equal(m.to_array(), [0.25, 1.5, 2.0, 3.0, 1.0, 2.0, 3.0, 4.0])
    free = Measurement(t=0.0, position=0.1)
    assert free.force == 0.0 and free.reference == 0.0 and free.true_state is None
    assert np.all(np.isnan(free.to_array()[M_X:]))
    assert Measurement.from_array(m.to_array()) == m and Measurement.from_array(free.to_array()) == free
    assert hash(Measurement(0.0, 1.0)) == hash(Measurement(0.0, 1.0))
    with pytest.raises(AttributeError, match="frozen"):
        m.position = 2.0


def test_n_joints_with_a_wrench_round_trip_through_the_vector():
    w = Wrench(force=(1.0, -2.0, 3.0), torque=(0.1, 0.2, 0.3), frame="tool")
    m = Measurement(0.5, [0.1, 0.2, 0.3], force=[4.0, 5.0, 6.0], reference=7.0,
                    true_state=np.arange(12.0).reshape(3, 4), wrench=w)
    layout = m.layout
    assert layout == SignalLayout(3, wrench=True, wrench_frame="tool")
    a = m.to_array()
    assert a.size == layout.size == 1 + 7 * 3 + 6
    np.testing.assert_array_equal(a[layout.position], [0.1, 0.2, 0.3])
    np.testing.assert_array_equal(a[layout.reference], [7.0, 7.0, 7.0])      # a number: every joint's
    np.testing.assert_array_equal(a[layout.wrench_slice], [1.0, -2.0, 3.0, 0.1, 0.2, 0.3])
    assert m["force[2]"] == 6.0 and m["wrench.Fy"] == -2.0 and m["w1[1]"] == 5.0
    back = Measurement.from_array(a, layout)
    assert back == m and back.wrench == w
    np.testing.assert_array_equal(back.true_state, m.true_state)
    out = np.empty(layout.size)
    assert m.to_array(out) is out
    with pytest.raises(ParameterError, match="length 8: expected 28"):
        m.to_array(np.empty(8))
    assert not m.position.flags.writeable


@pytest.mark.parametrize("kwargs, match", [
    (dict(t=math.nan, position=0.0), "Measurement.t = nan: expected a finite"),
    (dict(t=0.0, position=[0.0, 1.0], force=[1.0, 2.0, 3.0]), "force = .*expected 2 values, one per joint"),
    (dict(t=0.0, position=[0.0, 1.0], reference=[1.0]), "reference = .*expected 2 values"),
    (dict(t=0.0, position=[[0.0, 1.0]]), "position = .*expected a number or a 1-D sequence"),
    (dict(t=0.0, position=[]), "position = "),
    (dict(t=0.0, position=[0.0, math.nan]), r"position\[1\] = nan"),
    (dict(t=0.0, position=[0.0, 1.0], true_state=(1.0, 2.0, 3.0, 4.0)), r"expected \(2, 4\) values"),
    (dict(t=0.0, position=0.0, wrench=(1.0, 2.0, 3.0)), "expected a Wrench"),
])
def test_bad_measurements_are_refused_by_name(kwargs, match):
    with pytest.raises(ParameterError, match=match):
        Measurement(**kwargs)


def test_wrench_and_from_array_validation():
    with pytest.raises(ParameterError, match="Wrench.force = .*3-vector"):
        Wrench(force=(1.0, 2.0))
    with pytest.raises(ParameterError, match="frame = 'world'"):
        Wrench(frame="world")
    with pytest.raises(ParameterError, match="expected a SignalLayout"):
        Measurement.from_array(np.zeros(8), layout=2)
    with pytest.raises(ParameterError, match="length 8: expected 15"):
        Measurement.from_array(np.zeros(8), SignalLayout(2))
    np.testing.assert_array_equal(Wrench.from_array(np.arange(6.0)).to_array(), np.arange(6.0))


def test_command_names_its_torques():
    c = Command([0.5, -0.25])
    assert c.labels == ("torque[0]", "torque[1]") and c["torque[1]"] == -0.25 and c.n_joints == 2
    assert Command(0.5).torque == 0.5 and Command(0.5).labels == ("torque[0]",)
    assert Command.from_array(c.to_array()) == c
    np.testing.assert_array_equal(Command.torques(0.5, 1), [0.5])
    with pytest.raises(ParameterError, match="returned 3 torque"):
        Command.torques([1.0, 2.0, 3.0], 2)
    with pytest.raises(ParameterError, match="channel 'torque\\[2\\]'"):
        c["torque[2]"]
    with pytest.raises(ParameterError, match="Command.torque"):
        Command(math.inf)


def test_a_one_joint_law_steps_a_measurement_value_as_its_vector():
    law = ImpedanceController(K=5.0, D=1.0, Kc=0.02, Ti=2.0)
    a, b = law.initial_state(0.0, 1.0), law.initial_state(0.0, 1.0)
    for k in range(20):
        m = Measurement(k * law.Ts, 0.01 * k, 0.1 * k, 1.0)
        assert law.step(a, m) == law.step(b, m.to_array())
    np.testing.assert_array_equal(a, b)


def test_independent_joints_step_as_their_laws_alone():
    laws = [ImpedanceController(K=5.0, D=1.0, Kc=0.02, Ti=2.0),
            DirectForceController(force_gain=0.1, force_integral_time=1.0, position_gain=0.5,
                                  velocity_gain=0.05)]
    both = Independent(laws)
    assert both.n_joints == 2 and both.Ts == laws[0].Ts and both.reference_unit == ("rad", "N")
    state = both.initial_state(np.array([0.1, 0.2]), np.array([1.0, 3.0]))
    alone = [law.initial_state(q, r) for law, q, r in zip(laws, (0.1, 0.2), (1.0, 3.0))]
    rng = np.random.default_rng(1)
    for k in range(50):
        q, f = rng.normal(size=2), np.abs(rng.normal(size=2))
        u = both.step(state, Measurement(k * both.Ts, q, f, [1.0, 3.0]))
        for j, law in enumerate(laws):
            assert u[j] == law.step(alone[j], Measurement(k * both.Ts, q[j], f[j], [1.0, 3.0][j]))
            np.testing.assert_array_equal(both.joint_state(state, j), alone[j])
    assert both.command(u).labels == ("torque[0]", "torque[1]")


def test_independent_refuses_mixed_periods_and_non_laws():
    with pytest.raises(ParameterError, match="Ts = 0.01: expected the period"):
        Independent([ImpedanceController(K=5.0, D=1.0, Kc=0.02, Ti=2.0),
                     ImpedanceController(K=5.0, D=1.0, Kc=0.02, Ti=2.0, Ts=0.01)])
    with pytest.raises(ParameterError, match="laws\\[0\\] = 3"):
        Independent([3])
    with pytest.raises(ParameterError, match="non-empty sequence"):
        Independent([])
