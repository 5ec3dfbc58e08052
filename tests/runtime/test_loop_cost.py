"""The loop's lighter per-cycle work: the adaptive waker and the recorder's unchecked append.

No timing is asserted: the waker runs on a fake clock, the recorder's rows are compared.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from forcekit.runtime._log import FlightRecorder, read_log
from forcekit.runtime._loop import _SPIN, LOG_COLUMNS, _Waker


class _FakeClock:
    """A clock that advances 1 us per read; a sleep that overshoots by ``late``."""

    def __init__(self, late: float) -> None:
        self.now, self.late, self.reads_spinning = 0.0, late, 0

    def clock(self) -> float:
        self.now += 1e-6
        return self.now

    def sleep(self, seconds: float) -> None:
        self.now += seconds + self.late


@pytest.mark.parametrize("late", [0.0, 8e-5, 5e-4])
def test_waker_never_returns_early_and_spins_only_the_wakeup_spread(late):
    fake = _FakeClock(late)
    wait = _Waker(clock=fake.clock, sleep=fake.sleep)
    Ts, spins = 1e-3, []
    for k in range(1, 400):
        deadline = k * Ts
        fake.now = deadline - 0.5 * Ts          # the cycle's work ended half a period early
        before = fake.now
        reached = wait(deadline)
        assert reached >= deadline              # never before its deadline
        spins.append(reached - before)
    settled = np.array(spins[200:])
    margin = wait.margin
    assert 0.0 <= margin <= _SPIN
    # the margin settles at the wake-up delay (within its step and the clock's 1 us reads),
    # so the time from the end of the work to the start of the cycle is half a period plus
    # at most a few microseconds; the old fixed 0.2 ms spin started on time too, but a sleep
    # late by 80 us then spun 120 us of every period
    expected = min(late, _SPIN)
    assert abs(margin - expected) <= 1e-5
    woke = settled - 0.5 * Ts                    # how late the cycle started (fake seconds)
    if late <= _SPIN:
        assert woke.max() <= 1e-5
    else:                                       # a sleep later than the spin window: late cycles
        assert woke.min() >= late - _SPIN - 1e-5


def test_waker_does_not_sleep_past_a_deadline_already_reached():
    fake = _FakeClock(1e-3)
    wait = _Waker(clock=fake.clock, sleep=fake.sleep)
    fake.now = 5.0
    margin = wait.margin
    assert wait(4.0) == pytest.approx(5.0 + 1e-6)   # at once: one clock read, no sleep
    assert wait.margin == margin                      # no sleep, nothing learnt


def test_append_row_writes_what_append_writes(tmp_path: Path):
    rows = [(k, k * 1e-3, np.sin(k), -0.0, np.nan, np.inf, 0.25 * k, 1e-6 * k, k % 3, k % 2, -(k % 5))
            for k in range(257)]
    for method, name in (("append", "checked.fklog"), ("append_row", "fast.fklog")):
        with FlightRecorder(tmp_path / name, LOG_COLUMNS, batch_rows=50) as rec:
            for row in rows:
                getattr(rec, method)(row)
            assert rec.rows == len(rows)
    checked, fast = read_log(tmp_path / "checked.fklog"), read_log(tmp_path / "fast.fklog")
    assert fast.complete and fast.rows == len(rows)
    for name in checked.columns:
        assert fast.columns[name].dtype == checked.columns[name].dtype
        assert fast.columns[name].tobytes() == checked.columns[name].tobytes()


def test_append_row_refuses_a_row_numpy_cannot_store(tmp_path: Path):
    with FlightRecorder(tmp_path / "bad.fklog", LOG_COLUMNS) as rec:
        rec.append_row((0,) * len(LOG_COLUMNS))
        with pytest.raises((TypeError, ValueError, OverflowError)):
            rec.append_row((1, 0.0, "x", 0, 0, 0, 0, 0, 0, 0, 0))
        assert rec.rows == 1
    assert read_log(tmp_path / "bad.fklog").rows == 1


class _CountingEvent:
    """An Event that counts the watchdog's timed waits."""

    def __init__(self, event) -> None:
        self.event, self.waits = event, 0

    def wait(self, timeout=None):
        self.waits += 1
        return self.event.wait(timeout)

    def set(self):
        self.event.set()


def test_io_watchdog_wakes_once_per_timeout_not_four_times():
    from forcekit.runtime._loop import _IoWatchdog

    class Backend:
        def write(self, torque):
            pass

        def stop(self):
            pass

    dog = _IoWatchdog(Backend(), supervisor=None, timeout=0.25, recorder=None, zero=0.0)
    counting = _CountingEvent(dog._done)
    dog._done = counting
    try:
        for k in range(30):                      # a loop arming and disarming as it runs
            dog.arm("read", k, 0.0)
            dog.disarm()
            counting.event.wait(0.01)
    finally:
        dog.close()
    # ~0.3 s of arming: the first wait was already under way, then at most one more
    # (the old poll at timeout / 4 woke four times a timeout); a loaded machine wakes less
    assert counting.waits <= 3
    assert not dog.fired
