"""
``demo``: plant, controller, reference and recorder in one process, the paper scenario.

Runs for ``duration`` seconds with the additive fault at ``fault_time``,
records every contract topic into ``<output_dir>/<run>/bag``, then computes the
metrics JSON from the bag (the same code as ``dtdo analyze``), writes it and
the figures to the run folder and prints both.
"""

import os
import sys
import time

import rclpy
from rclpy.clock import Clock, ClockType
from rclpy.executors import ExternalShutdownException
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter

from .controller_node import ControllerNode
from .params import declare
from .plant_node import PlantNode
from .recorder_node import RecorderNode
from .reference_node import ReferenceNode
from ..params.nodes import DEMO_PARAMETERS

# The controller of the paper scenario, beside quad_plant_sim's paper model (its defaults).
PAPER_CONTROLLER = [
    Parameter('design.imu_rate', value=1000.0),  # the plant's Imu
    # The recovery's quaternion and body-rate law is a rigid body's; the paper's plant takes
    # moments as Euler-angle accelerations. Engaged there after an Imu gap of 0.2 s under the
    # fault it lost the vehicle (angles past 3 rad, then rates past 500 rad/s), where the
    # DTDO started afresh on the Euler angles nearest the reference flies it back.
    Parameter('recovery.enabled', value=False),
    # The paper's plant measures its rates exactly; it has no gyro range. After an Imu gap of
    # 2 s under its fault it spins at about 250 rad/s, and a rate clipped to the default 50 is
    # the limit, not the rate: neither the law nor the check of the Euler solution across the
    # gap (live/branch.py) can use it (offline, 4 of 11 phases lost at 50, none at 1000).
    Parameter('max_rate', value=1000.0)]


def run_demo(context=None, overrides=None):
    """Run the demo; return ``(metrics or None, run folder)``."""
    # The recorder's writer thread shares the GIL with the control loop: hand it over
    # every 0.5 ms (default 5 ms) so a long write cannot delay a tick noticeably.
    sys.setswitchinterval(5e-4)
    params = [Parameter(k, value=v) for k, v in (overrides or {}).items()]
    holder = Node('dtdo_demo', context=context, parameter_overrides=params)
    opts = declare(holder, DEMO_PARAMETERS)
    folder = os.path.abspath(os.path.join(
        opts['output_dir'], time.strftime('paper_%Y%m%d_%H%M%S', time.localtime())))
    os.makedirs(folder, exist_ok=True)
    executor = EventsExecutor(context=context)
    nodes = []
    if opts['record']:
        nodes.append(RecorderNode(context=context, parameter_overrides=[
            Parameter('output', value=os.path.join(folder, 'bag')),
            Parameter('scenario', value='paper')]))
    sim = [Parameter('use_sim_time', value=True)] if opts['lockstep'] else []
    # The controller first: it designs its gains at configure (gains: auto), and the plant's
    # clock (and its fault) should start when there is a controller to fly it.
    controller = ControllerNode(context=context, parameter_overrides=sim + PAPER_CONTROLLER)
    plant = PlantNode(context=context, parameter_overrides=[
        Parameter('fault.onset_time', value=opts['fault_time']),
        Parameter('publish_clock', value=opts['lockstep'])])
    nodes += [plant, controller, ReferenceNode(context=context, parameter_overrides=sim)]
    for n in nodes:
        executor.add_node(n)
    steady = Clock(clock_type=ClockType.STEADY_TIME)
    end = steady.now().nanoseconds + int(opts['duration'] * 1e9)

    def running():
        if plant.lockstep is not None:  # sim time: the run lasts `duration` of the plant's clock
            return plant.lockstep.sim_ns - 1_000_000_000 < int(opts['duration'] * 1e9)
        return steady.now().nanoseconds < end

    try:
        while running() and rclpy.ok(context=context):
            executor.spin_once(timeout_sec=0.05)
    finally:
        if opts['record']:
            nodes[0].close()
        for n in nodes:
            executor.remove_node(n)
            n.destroy_node()
        holder.destroy_node()
        executor.shutdown()
    if not opts['record']:
        return None, folder
    from ..bags import analyze as analysis

    run = analysis.load(os.path.join(folder, 'bag'))
    metrics = analysis.compute_metrics(run)
    with open(os.path.join(folder, 'metrics.json'), 'w', encoding='utf-8') as fh:
        fh.write(metrics.to_json() + '\n')
    if opts['figures']:
        analysis.figures(run, folder)
    return metrics, folder


def main(args=None):
    """Entry point: run, print the metrics JSON and the run folder; exit 3 if diverged."""
    rclpy.init(args=args)
    code = 0
    try:
        metrics, folder = run_demo()
        if metrics is not None:
            print(metrics.to_json())
            code = 3 if metrics.diverged else 0
        print(f'run folder: {folder}', file=sys.stderr)
    except (KeyboardInterrupt, ExternalShutdownException):
        code = 130
    finally:
        rclpy.try_shutdown()
    return code


if __name__ == '__main__':
    sys.exit(main())
