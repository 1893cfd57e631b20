"""One ``main()`` for every node: init, spin with the EventsExecutor, clean shutdown."""

import functools
import gc
import signal
import sys

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.experimental import EventsExecutor
from rclpy.signals import SignalHandlerOptions

from rclpy.exceptions import ParameterException

from .entry import received, take_signals
from ..core.exceptions import DtdoError
from ..live.periodic import PeriodicThread


def run(node_factory, args=None, on_exit=None, name=None):
    """
    Create the node, spin it until SIGINT/SIGTERM, then tidy up (jazzy demo_nodes_py style).

    The EventsExecutor is several times cheaper per callback than the
    SingleThreadedExecutor (measured in the README). SIGINT and SIGTERM only
    set a flag: a KeyboardInterrupt raised inside a timer callback made the
    executor log ``[FATAL] Exception in 'timers' callback`` and sometimes the
    process exit 1. ``spin_once`` with a timeout returns to the loop at least
    every 0.1 s to see the flag. A signal that came while the process was still
    importing (the executables take the signals first, :mod:`.entry`) ends the
    run before the node is built. ``on_exit(node)`` runs before the node is
    destroyed (the controller publishes zero torque there, the recorder closes
    its bag); the exit code is 0.

    Once the node is built, ``gc.freeze()`` moves everything the imports and the
    set-up made into the collector's permanent generation: a full collection then
    walks only what the loop allocates, not rclpy's and numpy's objects (a 33 ms
    pause in a 40 s soak before).
    """
    previous = take_signals()  # a signal from before (the executables take them first) stays
    stop = received
    if stop:  # stopped while still importing: no node to build
        _restore(previous)
        return
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    node = None
    try:
        try:
            node = node_factory()
        except (DtdoError, ParameterException) as exc:  # a parameter it cannot fly: one line
            print(f'{name or "node"}: error: {_reason(exc)}', file=sys.stderr)
            raise SystemExit(2) from None
        gc.freeze()
        executor = EventsExecutor()
        executor.add_node(node)
        _realtime(node)  # after the executor: its threads exist now
        while not stop and rclpy.ok():
            executor.spin_once(timeout_sec=0.1)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        try:
            if node is not None:
                if on_exit is not None:
                    on_exit(node)
                node.destroy_node()
        finally:
            rclpy.try_shutdown()
            _restore(previous)


def _reason(exc):
    """Return the message of a refused parameter without rclpy's repetitions."""
    text = str(exc)
    return text.split('Invalid value for parameter: ', 1)[-1]


def locked(method):
    """
    Run a node's callback holding ``self._lock``.

    The plant's physics and the controller's tick run on threads of their own
    (:class:`~dtdo_attitude.live.periodic.PeriodicThread`) that hold the same lock
    while they step: a callback never sees, nor changes, a state half stepped.
    """
    @functools.wraps(method)
    def call(self, *args):
        with self._lock:
            return method(self, *args)
    return call


class TimerLoop:
    """
    Call ``step()`` on an rclpy timer on ``clock``, holding ``lock``, until :meth:`stop`.

    The loop for simulation time (``/clock``), lockstep and paper mode, which a
    steady-clock thread cannot follow. It fails as :class:`PeriodicThread` does:
    a step that raises destroys the timer, ``error`` holds the exception and
    ``on_error(exc)`` is called once, instead of the exception unwinding the
    executor and the process.
    """

    def __init__(self, node, period, step, lock, on_error=None, clock=None):
        self._node, self._step, self._lock, self._on_error = node, step, lock, on_error
        self.error = None
        self._timer = node.create_timer(period, self._call, clock=clock)

    def _call(self):
        try:
            with self._lock:
                self._step()
        except Exception as exc:  # noqa: B902 - any failure ends the loop, reported
            self.error = exc
            self.stop()
            if self._on_error is not None:
                self._on_error(exc)

    @property
    def running(self):
        """Return whether the timer still calls ``step``."""
        return self._timer is not None

    def stop(self):
        """Destroy the timer (also from inside ``step``); no call starts after this."""
        if self._timer is not None:
            self._node.destroy_timer(self._timer)
            self._timer = None


def start_loop(node, period, step, lock, on_error, name, clock=None):
    """
    Start calling ``step()`` every ``period`` s; return the loop (``stop()``, ``running``).

    With ``clock`` (the ROS clock with ``use_sim_time``, lockstep, paper mode) it is
    a :class:`TimerLoop` on that clock. Without, a
    :class:`~dtdo_attitude.live.periodic.PeriodicThread` named ``name``: one thread
    waking to absolute deadlines on the steady clock, where an rclpy timer under the
    EventsExecutor wakes rclpy's timer thread and then queues behind the executor's
    callbacks. Either holds ``lock`` while it steps and reports a step that raises
    to ``on_error`` once.
    """
    if clock is not None:
        return TimerLoop(node, period, step, lock, on_error, clock)
    loop = PeriodicThread(period, step, lock, on_error, name=name)
    loop.start()
    return loop


def set_fifo_priority(priority, tasks_dir='/proc/self/task'):
    """
    Put every thread of this process under ``SCHED_FIFO`` at ``priority``; return a reason or None.

    Every thread, like ``chrt -a -p``: the executor's wait, the DDS receive
    thread that delivers the Imu and the callbacks all stand between a timer
    and its torque. Refused (no root, no rtprio limit, not Linux), nothing is
    changed and the reason names the priority and the way to allow it.
    """
    import os

    try:
        param = os.sched_param(priority)
        for tid in os.listdir(tasks_dir):
            os.sched_setscheduler(int(tid), os.SCHED_FIFO, param)
    except (AttributeError, OSError) as exc:  # AttributeError: no sched_setscheduler
        if hasattr(os, 'sched_setscheduler'):
            for tid in os.listdir(tasks_dir):  # undo a partial change
                try:
                    os.sched_setscheduler(int(tid), os.SCHED_OTHER, os.sched_param(0))
                except OSError:
                    pass
        return (f'thread_priority {priority}: SCHED_FIFO refused ({type(exc).__name__}: {exc}); '
                'running at normal priority. Allow it with an rtprio limit (ros2_control\'s '
                'controller manager guide: a realtime group with rtprio 99 in '
                '/etc/security/limits.conf) or run as root')
    return None


def _realtime(node):
    """Apply a node's ``thread_priority`` parameter (if it has one); record what applies."""
    if not node.has_parameter('thread_priority'):
        return
    priority = node.get_parameter('thread_priority').value
    node.thread_priority = 0
    if priority:
        reason = set_fifo_priority(priority)
        if reason:
            node.get_logger().warn(reason)
        else:
            node.thread_priority = priority
            node.get_logger().info(f'every thread runs SCHED_FIFO at priority {priority}')


def _restore(previous):
    """Put the signal handlers from before :func:`run` back; forget the signals it took."""
    for s, handler in previous.items():
        signal.signal(s, handler)
    received.clear()


def loop_clock(node):
    """
    Return the clock a node's loop runs on: the ROS clock with ``use_sim_time``, else steady.

    One clock per node, used for its timers, its timeouts and its stamps' checks:
    with ``use_sim_time`` (Gazebo, SITL, a bag played with ``--clock``) the loop follows
    ``/clock``; without it a steady clock keeps a wall-clock step from shifting the loop.
    """
    from rclpy.clock import Clock, ClockType

    if node.get_parameter('use_sim_time').value:
        return node.get_clock()
    return Clock(clock_type=ClockType.STEADY_TIME)


def clock_readers(node):
    """
    Return ``(loop_now, stamp_ns)``: the node's loop time (s) and its stamp time (ns), fast.

    Without ``use_sim_time`` the loop clock is the steady clock and stamps are system
    time, which ``time.monotonic`` and ``time.time_ns`` read (the same clocks rclpy's
    STEADY_TIME and ROS_TIME read, CLOCK_MONOTONIC and CLOCK_REALTIME) without making
    rclpy ``Time`` objects: a 1 kHz plant reads them several times a period. With
    ``use_sim_time`` both follow the node's ROS clock (``/clock``).
    """
    import time

    if node.get_parameter('use_sim_time').value:
        clock = node.get_clock()
        return (lambda: clock.now().nanoseconds * 1e-9), (lambda: clock.now().nanoseconds)
    return time.monotonic, time.time_ns
