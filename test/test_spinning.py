"""Tests of ``ros.spinning``'s loops: an rclpy timer's and a thread's, chosen by a clock."""

import threading

from rclpy.clock import Clock, ClockType

from dtdo_attitude.live.periodic import PeriodicThread
from dtdo_attitude.ros.spinning import TimerLoop, start_loop


def test_a_clock_gives_a_timer_loop_that_steps_holding_the_lock(ros):
    node, lock, held = ros.node('looped'), threading.Lock(), []
    loop = start_loop(node, 0.005, lambda: held.append(lock.locked()), lock, None, 'tick',
                      clock=Clock(clock_type=ClockType.STEADY_TIME))
    assert isinstance(loop, TimerLoop)
    assert ros.spin(5.0, until=lambda: len(held) >= 5)
    loop.stop()
    n = len(held)
    ros.spin(0.05)
    assert all(held) and len(held) == n and not loop.running  # no call after stop


def test_a_raising_timer_step_stops_the_loop_and_is_reported_once_not_raised(ros):
    node, reported, calls = ros.node('looped'), [], []

    def bad():
        calls.append(1)
        raise FloatingPointError('the vehicle left the float range')
    loop = TimerLoop(node, 0.005, bad, threading.Lock(), reported.append,
                     Clock(clock_type=ClockType.STEADY_TIME))
    assert ros.spin(5.0, until=lambda: reported)
    ros.spin(0.05)  # the executor keeps spinning: the exception did not unwind it
    assert calls == [1] and reported == [loop.error] and not loop.running
    assert isinstance(loop.error, FloatingPointError)


def test_a_step_may_stop_its_own_timer_loop(ros):
    node, calls = ros.node('looped'), []
    holder = {}

    def once():
        calls.append(1)
        holder['loop'].stop()
    holder['loop'] = TimerLoop(node, 0.005, once, threading.Lock(), None,
                               Clock(clock_type=ClockType.STEADY_TIME))
    ros.spin(0.1)
    assert calls == [1] and not holder['loop'].running


def test_no_clock_gives_a_started_thread_named_for_the_loop(ros):
    calls = []
    loop = start_loop(ros.node('looped'), 0.002, lambda: calls.append(1), threading.Lock(),
                      None, 'physics')
    try:
        assert isinstance(loop, PeriodicThread) and loop.running
        assert any(t.name == 'physics' for t in threading.enumerate())
        assert loop.join(timeout=0.1) is False  # still running
        assert len(calls) > 0
    finally:
        assert loop.stop()
