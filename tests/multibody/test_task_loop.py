"""simulate_task's compiled loop (whole cycles in one compiled call) against its Python loop.

The compiled loop runs, cycle after cycle, what the Python loop does with the law's
compiled step and the backend's compiled period: the measurement from the record, the
law's sample, the torques, the physics, the forward pass, the record and the pen-board
contact (read from MuJoCo's contact list in place).  Every signal of a run must equal
the Python loop's to the last bit; the Python loop is taken wherever the compiled one
cannot follow (a MujocoArm subclass, a sensor effect, a push, a trajectory with no
compiled form, a sample left to the law's Python step).
"""

from __future__ import annotations

import dataclasses
import functools

import numpy as np
import pytest

from forcekit import DivergenceError
from forcekit.multibody import (Circle, Hold, HybridForcePosition, MujocoArm, Whiteboard,
                                irb2000_arm, simulate_task)
from forcekit.multibody._mujoco_c import AVAILABLE, data_layout

TS = 0.005
pytestmark = pytest.mark.skipif(not AVAILABLE or data_layout() is None,
                                reason="MuJoCo's library or MjData's layout not at hand")


class _PythonLoop(MujocoArm):
    """The same backend, of a subclass: simulate_task steps it cycle by cycle in Python."""


class _Given:
    """A trajectory of the user's own (no compiled form)."""

    def __init__(self, point):
        self.point = np.asarray(point, dtype=float)

    def position(self, t):
        return self.point + 0.01 * np.array([np.sin(3 * t), 0.0, 0.0])

    def velocity(self, t):
        return 0.03 * np.array([np.cos(3 * t), 0.0, 0.0])


@pytest.fixture(scope="module")
def board_arm():
    arm = irb2000_arm(board=Whiteboard(tilt_deg=5.0))
    board = arm.board
    c, u, v, d = board.surface_point, board.axis_u, board.axis_v, board.push_direction
    q0 = arm.kinematics().solve_position(c + 0.05 * u - 0.001 * d, np.asarray(arm.home, dtype=float))
    circle = Circle(c, 0.05, u, v, period_s=0.6, start_s=0.05, ramp_s=0.05)
    law = HybridForcePosition(arm, push_direction=d, force_reference_N=5.0, trajectory=circle, Ts=TS)
    return arm, law, q0


def _fields(result):
    return {f.name: getattr(result, f.name) for f in dataclasses.fields(result)}


def _assert_identical(a, b):
    for name, value in _fields(a).items():
        other = getattr(b, name)
        if isinstance(value, np.ndarray):
            assert value.shape == other.shape, name
            np.testing.assert_array_equal(value, other, err_msg=name)
        else:
            assert value == other, name


def _counting(monkeypatch):
    calls = []
    original = MujocoArm._run_compiled

    def counted(self, *args):
        calls.append(self._k)
        return original(self, *args)

    monkeypatch.setattr(MujocoArm, "_run_compiled", counted)
    return calls


def test_the_compiled_loop_equals_the_python_loop_in_contact(board_arm, monkeypatch):
    arm, law, q0 = board_arm
    calls = _counting(monkeypatch)
    fast = simulate_task(arm, law, duration=0.4, q0=q0)
    assert calls == [1]                       # the first cycle in Python (the state), then one call
    slow = simulate_task(arm, law, duration=0.4, q0=q0, backend=_PythonLoop(arm, q0=q0))
    assert calls == [1]
    assert fast.normal_force[-40:].min() > 1.0        # pressing the board: the contact path ran
    assert np.abs(fast.contact_wrench[-40:, 3:]).max() > 0.0
    _assert_identical(fast, slow)


def test_the_compiled_loop_equals_the_python_loop_in_free_space(monkeypatch):
    arm = irb2000_arm()
    kin = arm.kinematics()
    kin.update(np.asarray(arm.home, dtype=float))
    law = HybridForcePosition(arm, trajectory=Hold(np.asarray(kin.position) + (0.02, 0.0, -0.01)), Ts=TS,
                              force_reference_N=0.0)
    calls = _counting(monkeypatch)
    fast = simulate_task(arm, law, duration=0.3)
    assert calls == [1]
    slow = simulate_task(arm, law, duration=0.3, backend=_PythonLoop(arm))
    assert np.all(fast.normal_force == 0.0)
    assert np.ptp(fast.tool_position[:, 0]) > 1e-3      # it moved to the hold point
    _assert_identical(fast, slow)


def test_the_python_loop_is_taken_where_it_must_be(board_arm, monkeypatch):
    from forcekit.runtime import WrenchSensorEffects

    arm, law, q0 = board_arm
    calls = _counting(monkeypatch)
    simulate_task(arm, law, duration=0.05, q0=q0, sensor=functools.partial(WrenchSensorEffects))
    simulate_task(arm, dataclasses.replace(law, compiled=False), duration=0.05, q0=q0)
    given = dataclasses.replace(law, trajectory=_Given(law.trajectory.centre_m))
    assert given._compiled_step is not None             # compiled, its reference in Python
    simulate_task(arm, given, duration=0.05, q0=q0)
    pushed = MujocoArm(arm, q0=q0)
    pushed.apply_force([0.0, 0.0, 1.0])
    simulate_task(arm, law, duration=0.05, q0=q0, backend=pushed)
    assert calls == []


def test_without_mjdata_s_layout_the_python_loop_and_the_bindings_run(board_arm, monkeypatch):
    from forcekit.multibody import _mujoco_c

    arm, law, q0 = board_arm
    fast = simulate_task(arm, law, duration=0.2, q0=q0)
    monkeypatch.setattr(_mujoco_c, "_LAYOUT", [None])         # as where the offsets are not found
    calls = _counting(monkeypatch)
    slow = simulate_task(arm, law, duration=0.2, q0=q0)
    assert calls == []
    assert slow.normal_force[-10:].min() > 1.0          # the bindings' contact list
    _assert_identical(fast, slow)


def test_a_sample_left_to_python_is_handed_over_and_the_loop_goes_on(monkeypatch):
    """Near a singularity the law's compiled sample hands over to its Python step (the damped
    inverse): the loop stops there, Python does the cycle, the loop resumes; bit for bit."""
    arm = irb2000_arm()
    q0 = np.array([0.0, 1.9, 1.9])             # s_min(J) below 2 dls_damping: every sample
    law = HybridForcePosition(arm, Ts=TS, inertia_decoupling=True, force_reference_N=0.0)
    calls = _counting(monkeypatch)
    fast = simulate_task(arm, law, duration=0.05, q0=q0)
    assert calls == list(range(1, 10))         # each cycle handed over, the loop tried again
    slow = simulate_task(arm, law, duration=0.05, q0=q0, backend=_PythonLoop(arm, q0=q0))
    _assert_identical(fast, slow)


def test_divergence_is_raised_at_the_same_time():
    arm = irb2000_arm()
    kin = arm.kinematics()
    kin.update(np.asarray(arm.home, dtype=float))
    far = Hold(np.asarray(kin.position) + (0.2, 0.0, 0.0))      # it moves off fast
    law = HybridForcePosition(arm, Ts=TS, force_reference_N=0.0, trajectory=far)
    times = []
    for backend in (MujocoArm(arm, divergence_limit=0.05), _PythonLoop(arm, divergence_limit=0.05)):
        with pytest.raises(DivergenceError, match="exceeded 0.05 rad/s") as info:
            simulate_task(arm, law, duration=1.0, backend=backend)
        times.append(info.value.time)
    assert times[0] == times[1] and 0 < times[0] < 1.0


def test_the_contact_read_in_place_equals_the_bindings(board_arm):
    """MjData's contact list and counters where compiled code reads them: the bindings' values."""
    import ctypes

    arm, law, q0 = board_arm
    backend = MujocoArm(arm, q0=q0)
    simulate_task(arm, law, duration=0.2, q0=q0, backend=backend)
    data, layout = backend._data, data_layout()
    assert data.ncon > 0
    assert ctypes.c_int32.from_address(data._address + int(layout[0])).value == data.ncon
    row = np.zeros(backend._table.shape[1])
    backend._contact(data, row)                 # in place (compiled)
    backend._data_layout = None
    reference = np.zeros_like(row)
    backend._contact(data, reference)           # the bindings' contact list
    c = 4 * arm.n_joints
    assert row[c + 18] > 1.0
    np.testing.assert_array_equal(row, reference)
