"""Tests of ``live.periodic``: the plant's physics thread, on a fake clock and on the real one."""

import threading
import time

import pytest

from dtdo_attitude.live.periodic import PeriodicThread


class FakeTime:
    """A clock that only moves when slept on: each sleep lands ``late`` seconds past its end."""

    def __init__(self, late=0.0):
        self.t, self.late, self.extra = 100.0, late, {}

    def clock(self):
        return self.t

    def sleep(self, seconds):
        self.t += seconds + self.late + self.extra.pop(round(self.t, 9), 0.0)


def _run(period, n, fake, step=None, lock=None):
    """Run a PeriodicThread on ``fake`` until ``n`` calls; return the call times and it."""
    times, lock = [], lock or threading.Lock()

    def record():
        times.append(fake.clock())
        if step is not None:
            step()
        if len(times) == n:
            thread.stop()
    thread = PeriodicThread(period, record, lock, clock=fake.clock, sleep=fake.sleep)
    thread.start()
    assert thread.join(timeout=5.0)
    return times, thread


def test_calls_keep_to_absolute_deadlines_whatever_each_wake_up_is_late_by():
    # Every sleep ends 0.3 ms late: a relative-sleep loop would drift 0.3 ms a period; this
    # one calls at start + k T + 0.3 ms for every k, exactly.
    fake = FakeTime(late=3e-4)
    times, thread = _run(1e-3, 200, fake)
    assert len(times) == 200 and thread.calls == 200
    for k, t in enumerate(times, start=1):
        assert t == pytest.approx(100.0 + k * 1e-3 + 3e-4, abs=1e-9)


def test_a_wake_more_than_a_period_late_rebases_instead_of_bursting():
    fake = FakeTime()
    fake.extra[round(100.0 + 9e-3, 9)] = 5e-3  # the tenth sleep ends 5 periods late
    times, thread = _run(1e-3, 30, fake)
    gaps = [b - a for a, b in zip(times, times[1:])]
    assert thread.rebased == 1
    assert max(gaps) == pytest.approx(6e-3, abs=1e-9)  # the one late wake
    assert min(gaps) == pytest.approx(1e-3, abs=1e-9)  # no catch-up calls back to back


def test_the_latest_wake_and_the_longest_step_are_kept_apart():
    # One wake 2.5 ms late, and one call that takes 4 ms (the fake clock moves in the step).
    fake = FakeTime()
    fake.extra[round(100.0 + 4e-3, 9)] = 2.5e-3
    calls = []

    def step():
        calls.append(fake.t)
        if len(calls) == 12:
            fake.t += 4e-3
    _, thread = _run(1e-3, 20, fake, step=step)
    assert thread.latest_wake == pytest.approx(2.5e-3, abs=1e-9)
    assert thread.longest_step == pytest.approx(4e-3, abs=1e-9)


def test_the_step_runs_holding_the_lock():
    lock, held = threading.Lock(), []
    _run(1e-3, 5, FakeTime(), step=lambda: held.append(lock.locked()), lock=lock)
    assert held == [True] * 5 and not lock.locked()


def test_a_step_that_raises_ends_the_thread_and_is_reported_once():
    reported = []

    def bad():
        raise ArithmeticError('the vehicle left the float range')
    fake = FakeTime()
    thread = PeriodicThread(1e-3, bad, threading.Lock(), on_error=reported.append,
                            clock=fake.clock, sleep=fake.sleep)
    thread.start()
    assert thread.join(timeout=5.0)
    assert not thread.running and thread.calls == 0
    assert isinstance(thread.error, ArithmeticError) and reported == [thread.error]


def test_stop_ends_a_real_clock_thread_within_a_period_or_two():
    calls = []
    thread = PeriodicThread(0.01, lambda: calls.append(time.monotonic()), threading.Lock())
    thread.start()
    deadline = time.monotonic() + 10.0
    while len(calls) < 5 and time.monotonic() < deadline:  # a condition: load only slows it
        time.sleep(0.005)
    assert len(calls) >= 5 and thread.running
    assert thread.stop(timeout=2.0) and not thread.running
    n = len(calls)
    time.sleep(0.05)
    assert len(calls) == n  # no call after stop returned


@pytest.mark.parametrize('period', [0.0, -1e-3, float('nan')])
def test_a_period_that_is_not_positive_is_refused_by_name(period):
    with pytest.raises(ValueError, match='period: expected a positive number of seconds'):
        PeriodicThread(period, lambda: None, threading.Lock())
