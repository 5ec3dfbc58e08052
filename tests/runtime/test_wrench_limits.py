"""Task-space force limits: the supervisor checks the raw measured wrench before the law runs."""

from __future__ import annotations

import math

import numpy as np
import pytest

from forcekit import ParameterError
from forcekit.control import SignalLayout
from forcekit.runtime import (LOG_COLUMNS, RobotBackend, SafetyLimits, Supervisor, log_columns,
                              read_log, run_loop)

N = 3
TS = 0.002
LAYOUT = SignalLayout(N, wrench=True, wrench_frame="sensor")
Q0 = (0.1, -0.4, 0.9)


class _WrenchArm(RobotBackend):
    """Three joints held still; cycle k reads the wrench ``wrenches(k)`` (6,) from its sensor."""

    n_joints = N

    def __init__(self, wrenches) -> None:
        self.wrenches, self.k = wrenches, 0
        self.writes, self.stopped = [], False

    @property
    def layout(self) -> SignalLayout:
        return LAYOUT

    def start(self, Ts, n_cycles):
        self.k = 0

    def read(self, m):
        for j in range(N):
            m[1 + j], m[1 + N + j] = Q0[j], 0.0
        m[LAYOUT.wrench_slice] = self.wrenches(self.k)
        return True

    def write(self, torque):
        self.writes.append(np.array(torque, dtype=float))
        self.k += 1

    def stop(self):
        self.stopped = True


class _Law:
    """A three-joint law commanding 1 N m on every joint; it records the wrench each step saw."""

    Ts = TS
    n_joints = N
    layout = LAYOUT

    def __init__(self) -> None:
        self.seen, self.warm_up, self.states = [], [], 0

    def initial_state(self, position0, reference0=None):
        self.states += 1                # the first: the loop's throw-away warm-up state
        return np.array([float(self.states)])

    def step(self, state, m):
        (self.warm_up if state[0] == 1.0 else self.seen).append(m[LAYOUT.wrench_slice].copy())
        return np.ones(N)


def _scripted(default, at: dict):
    """Cycle k's wrench: ``at[k]`` if given, else ``default``."""
    return lambda k: np.array(at.get(k, default), dtype=float)


BELOW = (1.2, 1.6, 0.0, 0.05, 0.0, 0.0)               # |F| = 2 N, |T| = 0.05 N m
ABOVE = (1.8, 1.8, 1.8, 0.0, 0.0, 0.0)                # each component < 3 N, |F| = 3.118 N > 3 N


def test_force_limit_stops_in_the_first_cycle_over_it_with_zero_torque(tmp_path):
    arm, law = _WrenchArm(_scripted(BELOW, {k: ABOVE for k in range(7, 40)})), _Law()
    rep = run_loop(law, arm, duration=0.1, clock="simulated", log=tmp_path / "run.fklog",
                   limits=SafetyLimits(wrench_force=3.0))
    assert rep.status == "protective stop"
    fault = rep.fault
    assert fault.kind == "force limit" and fault.cycle == 7
    assert fault.value == pytest.approx(math.sqrt(3 * 1.8 ** 2)) and fault.limit == 3.0
    assert "wrench_force" in fault.message and fault.joint is None
    # the law never saw the over-limit reading: it stepped in cycles 0-6 only (and, before the
    # clock, on a finite zero wrench)
    np.testing.assert_array_equal(np.array(law.warm_up), np.zeros((3, 6)))
    assert len(law.seen) == 7
    np.testing.assert_array_equal(law.seen[-1], BELOW)
    # cycles 0-6 wrote the law's torque; the fault's cycle wrote nothing but the stop's zero
    assert len(arm.writes) == 8 and arm.stopped
    np.testing.assert_array_equal(np.array(arm.writes[:7]), np.ones((7, N)))
    np.testing.assert_array_equal(arm.writes[7], np.zeros(N))
    # the report and the log: the torque is zero from the fault's cycle on, the wrench logged
    assert rep.t.size == 8
    np.testing.assert_array_equal(rep.torque[7], np.zeros(N))
    np.testing.assert_array_equal(rep.wrench[6], BELOW)
    np.testing.assert_array_equal(rep.wrench[7], ABOVE)
    log = read_log(rep.log)
    assert list(log.columns) == [name for name, _ in log_columns(N, wrench=True)]
    assert log.units["wrench.Fx"] == "N" and log.units["wrench.Tz"] == "Nm"
    assert list(log.columns["fault"]) == [0] * 7 + [1]
    assert [log.columns[f"torque[{j}]"][7] for j in range(N)] == [0.0] * N
    np.testing.assert_array_equal(log.columns["wrench.Fz"], [0.0] * 7 + [1.8])


def test_torque_part_of_the_wrench_has_its_own_limit():
    twisted = (0.0, 0.0, 0.5, 0.3, 0.4, 0.0)             # |T| = 0.5 N m
    arm = _WrenchArm(_scripted(BELOW, {3: twisted}))
    rep = run_loop(_Law(), arm, duration=0.05, clock="simulated",
                   limits=SafetyLimits(wrench_force=3.0, wrench_torque=0.4))
    assert rep.fault.kind == "force limit" and rep.fault.cycle == 3
    assert rep.fault.value == pytest.approx(0.5) and rep.fault.limit == 0.4
    assert "wrench_torque" in rep.fault.message


def test_a_non_finite_wrench_is_a_held_dropout_not_a_force_limit():
    # decided like a joint's non-finite reading: the last good wrench is held and given to the
    # law, the dropout counted; an inf (a sensor fault, not a force) trips no force limit
    arm, law = _WrenchArm(_scripted(BELOW, {4: (math.nan,) + BELOW[1:],
                                            5: (0.0, math.inf, 0.0, 0.0, 0.0, 0.0)})), _Law()
    rep = run_loop(law, arm, duration=0.03, clock="simulated",
                   limits=SafetyLimits(wrench_force=3.0, stale_cycles=3))
    assert rep.completed
    assert list(rep.dropout[3:7]) == [0, 2, 2, 0]
    assert rep.counts["non_finite"] == 2 and rep.counts["dropouts"] == 1
    np.testing.assert_array_equal(law.seen[4], BELOW)         # held, finite
    np.testing.assert_array_equal(law.seen[5], BELOW)
    assert np.all(np.isfinite(rep.wrench))


def test_non_finite_wrench_readings_beyond_the_tolerance_are_a_stale_stop():
    arm = _WrenchArm(_scripted(BELOW, {k: (math.nan,) * 6 for k in range(2, 40)}))
    rep = run_loop(_Law(), arm, duration=0.05, clock="simulated",
                   limits=SafetyLimits(wrench_force=3.0, stale_cycles=3))
    assert rep.fault.kind == "stale measurement" and rep.fault.cycle == 5


def test_without_limits_a_large_wrench_runs_on_and_without_a_wrench_the_log_is_as_before(tmp_path):
    rep = run_loop(_Law(), _WrenchArm(_scripted(ABOVE, {})), duration=0.02, clock="simulated")
    assert rep.completed and rep.wrench.shape == (rep.t.size, 6)
    assert log_columns(1) == LOG_COLUMNS and log_columns(1, wrench=True)[:len(LOG_COLUMNS)] == LOG_COLUMNS
    assert [n for n, _ in log_columns(2)] == [n for n, _ in log_columns(2, wrench=True)][:-6]


def test_the_supervisor_checks_the_wrench_it_is_given():
    sup = Supervisor(SafetyLimits(wrench_force=10.0), TS, N)
    w = np.array([6.0, 8.0, 0.0, 0, 0, 0])               # exactly 10 N: not above
    sup.measurement(0, 0.0, list(Q0), [0.0] * N, True, w)
    assert sup.fault is None
    np.testing.assert_array_equal(sup.wrench, w)
    w2 = np.array([6.0, 8.0, 0.1, 0, 0, 0])
    sup.measurement(1, TS, list(Q0), [0.0] * N, True, w2)
    assert sup.fault.kind == "force limit" and sup.fault.cycle == 1
    assert sup.fault.value == pytest.approx(math.sqrt(100.01))


@pytest.mark.parametrize("name", ["wrench_force", "wrench_torque"])
@pytest.mark.parametrize("bad", [0.0, -1.0, math.nan, "3", True])
def test_wrench_limits_are_validated(name, bad):
    with pytest.raises(ParameterError, match=f"SafetyLimits.{name}"):
        SafetyLimits(**{name: bad})


def test_wrench_limits_default_off_and_in_the_dict():
    lim = SafetyLimits()
    assert lim.wrench_force == math.inf and lim.wrench_torque == math.inf
    assert lim.to_dict()["wrench_force"] is None
    assert SafetyLimits(wrench_force=5, wrench_torque=0.5).to_dict()["wrench_torque"] == 0.5
