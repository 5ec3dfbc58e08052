"""Injected faults through run_loop: each is detected, stopped safely (zero torque, then
stop()) or recorded, with its reason; and the deadline policy (skip, never burst)."""

from __future__ import annotations

import errno
import math
import threading
import time

import numpy as np
import pytest

from forcekit.control import ImpedanceController
from forcekit.control import SignalLayout, put_joint, put_time
from forcekit.models import ContactSpring, irb2000_joint1
from forcekit.runtime import FlightRecorder, SafetyLimits, SimulatedJoint, read_log, run_loop
from forcekit.runtime import _backend

ONE = SignalLayout(1)
Q, F = ONE.index("position[0]"), ONE.index("force[0]")
README_LIMITS = SafetyLimits(torque=0.6, force=20.0, position=(-1.0, 12.0), velocity=30.0)


def _law(**kw):
    return ImpedanceController(K=5.0, D=1.0, Kc=0.02, Ti=2.0, torque_limit=0.6, **kw)


class Recording(SimulatedJoint):
    """The README's simulated joint, recording every call (name, value, wall time)."""

    def __init__(self, **kw):
        super().__init__(irb2000_joint1(), contact=ContactSpring(k=5.0, lever_arm=0.006),
                         surface=7.0, **kw)
        self.calls = []
        self.cycle = 0

    def read(self, m):
        self.calls.append(("read", self.cycle, time.perf_counter()))
        return super().read(m)

    def write(self, torque):
        self.calls.append(("write", float(torque), time.perf_counter()))
        super().write(torque)
        self.cycle += 1

    def stop(self):
        self.calls.append(("stop", None, time.perf_counter()))
        super().stop()

    def writes(self):
        return [c[1] for c in self.calls if c[0] == "write"]

    def assert_zeroed_then_stopped(self):
        names = [c[0] for c in self.calls]
        assert names.count("stop") == 1 and names[-1] == "stop"
        assert names[-2] == "write" and self.calls[-2][1] == 0.0     # the loop's own zero first


# --- item 1: the deadline policy -----------------------------------------------------------

class _OverrunOnce:
    """A controller whose 10th step takes three periods (a page fault, a log flush ...)."""

    Ts = 0.01

    def __init__(self):
        self.steps = 0

    def initial_state(self, q, r):
        return np.zeros(1)

    def step(self, state, m):
        state[0] += 1
        if state[0] == 10:
            time.sleep(3 * self.Ts)
        return 0.0


def test_one_overrun_skips_to_the_next_boundary_and_never_bursts():
    joint = Recording()
    rep = run_loop(_OverrunOnce(), joint, duration=0.4, clock="realtime")
    Ts = _OverrunOnce.Ts
    assert rep.completed                                  # one overrun does not stop the loop
    k = 10 - 1                                             # the cycle whose step overran
    # the step took three periods: the two that wholly elapsed after its own are skipped
    assert rep.missed[k + 1] >= 2 and rep.counts["missed"] >= 2 and rep.counts["overruns"] >= 1
    assert rep.timing()["missed"] == rep.counts["missed"]
    slots = rep.t / Ts
    np.testing.assert_allclose(slots, np.round(slots), rtol=0, atol=1e-9)   # on boundaries
    assert rep.t[k + 1] - rep.t[k] >= 3 * Ts - 1e-12
    assert rep.cycles + rep.counts["missed"] == 40
    # no burst: never three commands within half a period (a catch-up fires them back to
    # back; a late wake-up followed by an on-time cycle may bring two close together)
    times = np.array([c[2] for c in joint.calls if c[0] == "write"][:-1])   # without the zero
    assert np.min(times[2:] - times[:-2]) > 0.5 * Ts
    log_missed = rep.missed.sum()
    assert log_missed == rep.counts["missed"]


class _SlowOnce(_OverrunOnce):
    """A controller whose 10th step takes 1.5 periods: the next cycle is late, not missed."""

    def step(self, state, m):
        state[0] += 1
        if state[0] == 10:
            time.sleep(1.5 * self.Ts)
        return 0.0


def test_a_cycle_less_than_a_period_late_runs_and_is_not_a_miss():
    rep = run_loop(_SlowOnce(), Recording(), duration=0.3, clock="realtime")
    Ts = _SlowOnce.Ts
    k = 10 - 1
    assert rep.completed
    assert rep.t[k + 1] - rep.t[k] == pytest.approx(Ts)   # the next slot runs, late
    assert rep.late[k + 1] >= 0.4 * Ts
    assert rep.missed[k + 1] == 0


def test_the_policy_is_in_the_log(tmp_path):
    path = tmp_path / "run.fklog"
    run_loop(_OverrunOnce(), Recording(), duration=0.2, clock="realtime", log=path)
    log = read_log(path)
    assert log.columns["missed"].sum() >= 2
    assert "skip" in log.meta["deadline_policy"]
    close = [e for e in log.events if e["event"] == "close"][0]
    assert close["counts"]["missed"] == log.columns["missed"].sum()


# --- item 12: unsafe stops ------------------------------------------------------------------

class StuckEncoder(Recording):
    """The encoder freezes at cycle ``at``: it keeps returning the same count."""

    def __init__(self, at, **kw):
        super().__init__(**kw)
        self.at, self.frozen = at, None

    def read(self, m):
        fresh = super().read(m)
        if self.cycle == self.at:
            self.frozen = m[Q]
        if self.cycle >= self.at:
            m[Q] = self.frozen
        return fresh


def test_a_stuck_encoder_is_detected_and_stopped():
    joint = StuckEncoder(at=20)
    rep = run_loop(_law(), joint, duration=5.0, reference=10.0, limits=README_LIMITS,
                   clock="simulated")
    assert rep.fault is not None and rep.fault.kind == "encoder stuck"
    assert 20 < rep.fault.cycle <= 20 + README_LIMITS.stuck_cycles + 2
    assert "encoder is taken as stuck" in rep.fault.message
    # stopped long before the arm reached the screen at 7 rad (it ran to 11 rad before)
    assert np.max(joint.states[:, 0]) < 3.0
    joint.assert_zeroed_then_stopped()


def test_no_false_stuck_encoder_on_the_readme_run():
    joint = Recording()
    rep = run_loop(_law(), joint, duration=20.0, reference=10.0, limits=README_LIMITS,
                   clock="simulated")
    assert rep.completed and rep.fault is None
    joint.assert_zeroed_then_stopped()


class Raising(Recording):
    def __init__(self, where, exc, at=30):
        super().__init__()
        self.where, self.exc, self.at = where, exc, at

    def read(self, m):
        if self.where == "read" and self.cycle == self.at:
            raise self.exc
        return super().read(m)

    def write(self, torque):
        if self.where == "write" and self.cycle == self.at and torque != 0.0:
            raise self.exc
        super().write(torque)


class RaisingLaw:
    Ts = 0.005

    def __init__(self, exc):
        self.exc = exc

    def initial_state(self, q, r):
        return np.zeros(1)

    def step(self, state, m):
        state[0] += 1
        if state[0] == 31:             # 3 warm-up steps are on their own state
            raise self.exc
        return 0.1


@pytest.mark.parametrize("where, exc, kind", [
    ("read", ConnectionResetError(104, "Connection reset by peer"), "backend error"),
    ("write", RuntimeError("driver fault 0x42"), "backend error"),
    ("read", KeyboardInterrupt(), "interrupted"),
    ("step", ValueError("bad gain"), "controller error"),
    ("step", RuntimeError("solver failed"), "controller error"),
])
def test_foreign_exceptions_make_a_protective_stop(tmp_path, where, exc, kind):
    path = tmp_path / "run.fklog"
    if where == "step":
        joint, law = Recording(), RaisingLaw(exc)
    else:
        joint, law = Raising(where, exc), _law()
    rep = run_loop(law, joint, duration=1.0, reference=10.0, clock="simulated", log=path)
    assert rep.status == "protective stop" and rep.fault.kind == kind
    assert rep.fault.cycle == 30
    if kind != "interrupted":
        assert type(exc).__name__ in rep.fault.message and str(exc) in rep.fault.message
    joint.assert_zeroed_then_stopped()
    log = read_log(path)
    assert log.complete
    fault = [e for e in log.events if e["event"] == "fault"]
    assert fault and fault[0]["fault"]["kind"] == kind


def test_every_stop_commands_zero_first():
    joint = Recording()
    rep = run_loop(_law(), joint, duration=10.0, reference=10.0, clock="simulated",
                   limits=SafetyLimits(force=5.0))
    assert rep.fault.kind == "force limit"
    joint.assert_zeroed_then_stopped()
    joint = Recording()
    assert run_loop(_law(), joint, duration=0.5, reference=10.0, clock="simulated").completed
    joint.assert_zeroed_then_stopped()


class BlockingRead(Recording):
    """``read`` hangs for ``hang`` seconds at cycle ``at`` (a dead network link)."""

    def __init__(self, at, hang):
        super().__init__()
        self.at, self.hang = at, hang
        self.lock = threading.Lock()

    def read(self, m):
        if self.cycle == self.at:
            self.calls.append(("hang", None, time.perf_counter()))
            time.sleep(self.hang)
        return super().read(m)


def test_a_blocked_read_is_watched(tmp_path):
    path = tmp_path / "run.fklog"
    joint = BlockingRead(at=20, hang=0.6)
    rep = run_loop(_law(), joint, duration=1.0, reference=10.0, clock="realtime", log=path,
                   limits=SafetyLimits(missed_deadlines=10**6))
    assert rep.fault is not None and rep.fault.kind == "read blocked"
    hang = next(c[2] for c in joint.calls if c[0] == "hang")
    zero = next(c for c in joint.calls if c[0] == "write" and c[2] > hang)
    assert zero[1] == 0.0
    # zeroed by the watchdog after io_timeout (4 periods = 20 ms), not after the 0.6 s hang
    assert zero[2] - hang < 0.3
    assert [c[0] for c in joint.calls].count("stop") == 1
    log = read_log(path)
    kinds = [e["event"] for e in log.events]
    assert "watchdog" in kinds and "fault" in kinds


def test_the_first_contact_costs_little_once_warmed_up():
    # The first located contact used SciPy's expm about ten times (6-70 ms on a busy
    # machine); now the compiled exponential, loaded by warm_up() before the clock.
    joint = Recording()
    joint.start(0.005, 200)
    joint.warm_up()
    m = np.full(ONE.size, np.nan)
    law, state = _law(), None
    costs = []
    for k in range(200):
        joint.read(m)
        put_time(m, k * 0.005)
        put_joint(m, 1, 0, m[Q], m[F], 10.0)
        state = law.initial_state(m[Q], 10.0) if state is None else state
        u = law.step(state, m)
        before = len(joint.events)
        t = time.thread_time()               # CPU time: not inflated by other jobs
        joint.write(u)
        if len(joint.events) > before:
            costs.append(time.thread_time() - t)
    assert len(costs) == 1 and costs[0] < 5e-3        # SciPy's: 29 ms of CPU under load


class Dropping(Recording):
    """Stale reads in cycles 50-52 and a NaN force reading at cycle 80."""

    def read(self, m):
        fresh = super().read(m)
        if 50 <= self.cycle <= 52:
            return False
        if self.cycle == 80:
            m[F] = math.nan
        return fresh


def test_dropouts_and_single_nan_readings_are_recorded(tmp_path):
    path = tmp_path / "run.fklog"
    rep = run_loop(_law(), Dropping(), duration=1.0, reference=10.0, clock="simulated", log=path)
    assert rep.completed
    assert rep.counts["stale"] == 3 and rep.counts["non_finite"] == 1 and rep.counts["dropouts"] == 2
    np.testing.assert_array_equal(np.flatnonzero(rep.dropout), [50, 51, 52, 80])
    log = read_log(path)
    np.testing.assert_array_equal(log.columns["dropout"][[50, 80]], [1, 2])
    events = [e for e in log.events if e["event"] == "dropout"]
    assert [(e["cycle"], e["cycles"], e["kinds"]) for e in events] == [
        (50, 3, ["stale"]), (80, 1, ["non-finite"])]


# --- item 10: bounded memory, a full disk ---------------------------------------------------

def test_the_report_keeps_a_bounded_number_of_rows():
    law = _law()
    full = run_loop(law, Recording(), duration=2.0, reference=10.0, clock="simulated")
    part = run_loop(law, Recording(), duration=2.0, reference=10.0, clock="simulated",
                    keep_rows=50)
    assert part.t.size == 50 and part.first_row == full.t.size - 50
    np.testing.assert_array_equal(part.position, full.position[-50:])
    np.testing.assert_array_equal(part.t, full.t[-50:])
    assert part.cycles == full.cycles and part.completed


def test_a_simulated_joint_refuses_a_horizon_it_cannot_hold():
    with pytest.raises(Exception, match="at most") as info:
        run_loop(_law(), Recording(), duration=1e12, reference=10.0, clock="simulated")
    assert str(_backend.MAX_SIMULATED_CYCLES) in str(info.value)
    assert "duration" in str(info.value)


def test_a_full_disk_is_a_log_fault(tmp_path, monkeypatch):
    calls = {"n": 0}
    real = FlightRecorder._write_batch

    def full_disk(self, buf, n):
        calls["n"] += 1
        if calls["n"] > 2:                 # rows of the first batches reach the disk
            raise OSError(errno.ENOSPC, "No space left on device")
        real(self, buf, n)

    monkeypatch.setattr(FlightRecorder, "_write_batch", full_disk)
    path = tmp_path / "run.fklog"
    joint = Recording()
    rep = run_loop(_law(), joint, duration=20.0, reference=10.0, clock="simulated", log=path)
    assert rep.status == "protective stop" and rep.fault.kind == "log error"
    assert "No space left" in rep.fault.message
    joint.assert_zeroed_then_stopped()
    log = read_log(path)
    fault = [e for e in log.events if e["event"] == "fault"]
    assert fault and fault[0]["fault"]["kind"] == "log error"


def test_a_log_failing_only_at_the_end_is_a_fault_event_too(tmp_path, monkeypatch):
    # the writer thread may meet the full disk after the loop's last append: the final
    # flush, before the closing events, still turns it into a fault and its event
    real = FlightRecorder._write_batch

    def full_at_the_end(self, buf, n):
        if buf[n - 1]["t"] >= 0.995:
            raise OSError(errno.ENOSPC, "No space left on device")
        real(self, buf, n)

    monkeypatch.setattr(FlightRecorder, "_write_batch", full_at_the_end)
    path = tmp_path / "run.fklog"
    rep = run_loop(_law(), Recording(), duration=1.0, reference=10.0, clock="simulated", log=path)
    assert rep.fault is not None and rep.fault.kind == "log error"
    events = read_log(path).events
    assert any(e["event"] == "fault" and e["fault"]["kind"] == "log error" for e in events)
