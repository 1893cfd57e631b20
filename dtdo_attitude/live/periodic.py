"""
A step called at a fixed rate on a thread of its own, to absolute deadlines.

``quad_plant_sim`` runs its 1 kHz physics on one: an rclpy timer under the
EventsExecutor wakes two threads per period (rclpy's timer thread, then the
executor's), a thread of its own wakes one. No ROS here: the node passes the
step, the lock its callbacks share with it, and what to do when the step raises.
"""

import threading
import time


class PeriodicThread:
    """
    Call ``step()`` every ``period`` seconds, holding ``lock``, until :meth:`stop`.

    Deadlines are absolute (``start + k * period`` on ``clock``), so wake-up
    latency does not accumulate into drift. A wake more than one period late
    re-bases the deadlines on now instead of calling ``step`` back to back to
    catch up: the step is told the time itself (the plant integrates the time
    that really passed), so a burst would only add CPU. A step that raises ends
    the thread: ``error`` holds the exception and ``on_error(exc)`` is called
    once (the node logs it and reports ERROR), so the failure is not silent.
    ``latest_wake`` and ``longest_step`` (s) tell the two causes of a long
    period apart: a late wake-up, or a call that took long (PX4's perf counters).
    ``deadline`` is the instant the call in progress is for (on ``clock``): a step
    that stamps its output with it runs on an exact grid, whatever its wake-up.

    Parameters
    ----------
    period : float
        Seconds between calls, > 0.
    step : callable
        Called with no arguments, with ``lock`` held.
    lock : threading.Lock
        The lock that every other user of ``step``'s state holds.
    on_error : callable, optional
        Called with the exception that ended the thread.
    clock, sleep : callable
        Monotonic seconds and a sleep of that many seconds (``time.monotonic`` and
        ``time.sleep``; a test passes a fake pair).
    name : str
        The thread's name (``physics`` in the plant node).

    """

    def __init__(self, period, step, lock, on_error=None, clock=time.monotonic,
                 sleep=time.sleep, name='periodic'):
        period = float(period)
        if not period > 0.0:
            raise ValueError(f'period: expected a positive number of seconds, got {period!r}')
        self.period, self._step, self._lock = period, step, lock
        self._on_error, self._clock, self._sleep = on_error, clock, sleep
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name=name, daemon=True)
        self.error = None
        self.calls = 0
        self.rebased = 0
        self.latest_wake = 0.0  # s: the latest a sleep ended after its deadline
        self.longest_step = 0.0  # s: the longest call (lock wait included)
        self.deadline = None  # the deadline the call in progress serves (clock s)

    def start(self):
        """Start calling ``step``; the first call comes one period from now."""
        self._thread.start()

    def stop(self, timeout=2.0):
        """Stop after the call in progress (if any), wait for the thread; say whether it ended."""
        self._stop.set()
        if self._thread.is_alive() and self._thread is not threading.current_thread():
            self._thread.join(timeout)
        return not self._thread.is_alive()

    def join(self, timeout=None):
        """Wait for the thread to end (:meth:`stop`, or a step that raised); say whether it did."""
        self._thread.join(timeout)
        return not self._thread.is_alive()

    @property
    def running(self):
        """Return whether the thread is still calling ``step``."""
        return self._thread.is_alive() and not self._stop.is_set()

    def _run(self):
        clock, sleep, period, stopped = self._clock, self._sleep, self.period, self._stop.is_set
        deadline = clock()
        while not stopped():
            deadline += period
            before = clock()
            if deadline > before:
                sleep(deadline - before)
            if stopped():
                return
            now = clock()
            late = now - max(deadline, before)  # the wake-up's own lateness, not an overrun's
            if late > self.latest_wake:
                self.latest_wake = late
            if now - deadline > period:  # more than a period late: no catch-up burst after
                deadline = now
                self.rebased += 1
            self.deadline = deadline
            try:
                with self._lock:
                    self._step()
            except Exception as exc:  # noqa: B902 - any failure ends the thread, reported
                self.error = exc
                if self._on_error is not None:
                    self._on_error(exc)
                return
            self.calls += 1
            took = clock() - now
            if took > self.longest_step:
                self.longest_step = took
