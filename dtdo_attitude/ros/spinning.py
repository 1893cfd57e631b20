"""One ``main()`` for every node: init, spin with the EventsExecutor, clean shutdown."""

import gc
import signal

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.experimental import EventsExecutor
from rclpy.signals import SignalHandlerOptions

from .entry import received, take_signals


def run(node_factory, args=None, on_exit=None):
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
        node = node_factory()
        gc.freeze()
        executor = EventsExecutor()
        executor.add_node(node)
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
