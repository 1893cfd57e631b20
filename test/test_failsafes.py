"""
Failsafes over real DDS: frozen inputs, bad stamps, the dead-man on both sides, live options.

Each test reproduces a way the vehicle used to be lost (see the failsafes issue) and
checks the bound that now holds.
"""

import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.parameter import Parameter

from conftest import Feeder
from dtdo_attitude.params.nodes import CONTROLLER_NODE_PARAMETERS
from dtdo_attitude.ros.controller_node import ControllerNode, _stop
from dtdo_attitude.ros.entry import NODE_COMMAND, NODE_MODULES
from dtdo_attitude.ros.plant_node import PlantNode
from dtdo_attitude.ros.reference_node import ReferenceNode

# The gains as set, not designed, on the law of the paper (no modelled input delay): the pairs
# below were found with it.
MANUAL = [Parameter('gains', value='manual'), Parameter('model.input_delay', value=0.0)]
HOLD = [Parameter('reference.type', value='hold'),
        Parameter('reference.amplitude', value=[0.1, -0.1, 0.05])]


def test_a_frozen_imu_is_flown_on_prediction_to_the_state_timeout_then_zero_torque(ros):
    # A frozen sensor repeats its last sample, stamp and all: each repeat is refused as a
    # duplicate, the tick flies the state predicted from the last good one until it is
    # state_timeout old, then zero torque with the cause named; back, it flies again. No
    # modelled input delay: the feeder's vehicle ignores the torque it would predict with.
    ctrl = ros.add(ControllerNode(context=ros.context, parameter_overrides=[
        Parameter('use_observer', value=False), Parameter('model.input_delay', value=0.0)]))
    feed = Feeder(ros)
    assert ros.spin(10.0, until=lambda: ctrl.loop.gate.accepted >= 20 and feed.flying())
    flying = np.array(feed.torques[-1][1])
    feed.frozen = True
    start = time.monotonic()
    ros.spin(5.0, until=lambda: len(feed.zeros_after(start)) >= 5)
    during = np.array([tq for t, tq in feed.torques if t > start])
    first_zero = feed.zeros_after(start)[0]
    # Before the failsafes the law ran on the frozen sample and the command ramped from 0.009
    # to 3.49 N m in 5 ticks; the prediction moves it by some percent at most.
    assert np.all(np.abs(during) <= 1.5 * np.abs(flying) + 1e-9)
    assert first_zero - start <= 0.05 + 2 * 0.01 + 0.01
    assert ctrl.loop.gate.dropped['stamp_duplicate'] >= 20
    feed.frozen = False
    assert ros.spin(5.0, until=feed.flying)
    assert np.allclose(feed.torques[-1][1], flying, rtol=0.2)


def test_an_imu_the_gate_refuses_is_reported_with_its_cause_not_as_stale(ros):
    # Found in the paper-mode flake: a vehicle spinning past 10x max_rate had every sample
    # refused (rate_implausible), and the controller said "imu stale" for two minutes.
    ctrl = ros.add(ControllerNode(context=ros.context))
    feed = Feeder(ros)
    statuses = []
    ros.node('diag').create_subscription(
        DiagnosticArray, '/diagnostics', lambda msg: statuses.extend(
            s for s in msg.status if s.name.endswith('control loop')), 10)
    assert ros.spin(10.0, until=lambda: ctrl.loop.gate.accepted >= 20 and feed.flying())
    feed.rates = (600.0, 0.0, 0.0)  # beyond 10 x max_rate (50 rad/s): a broken sensor
    start = len(statuses)
    assert ros.spin(10.0, until=lambda: any('imu refused' in s.message
                                            for s in statuses[start:]))
    message = next(s.message for s in statuses[start:] if 'imu refused' in s.message)
    assert 'samples rate_implausible since the last accepted one' in message, message
    assert feed.torques[-1][1] == (0.0, 0.0, 0.0)
    feed.rates = (0.0, 0.0, 0.0)  # the sensor is back: flying again, and no longer refused
    assert ros.spin(10.0, until=lambda: feed.flying() and not ctrl.loop.gate.refusals())
    feed.imu_on = False  # nothing arrives at all: that is stale, and says so
    start = len(statuses)
    assert ros.spin(10.0, until=lambda: any('imu stale' in s.message for s in statuses[start:]))


def test_a_reference_stamped_10_s_in_the_past_is_refused_not_extrapolated(ros):
    ctrl = ros.add(ControllerNode(context=ros.context))
    feed = Feeder(ros, ref_offset_ns=-10 * 10 ** 9)
    ros.spin(10.0, until=lambda: ctrl.loop.refs.dropped['stamp_too_old'] > 50)
    # Before: 85 -> 3242 N m. Now: every sample refused with its cause, zero torque.
    assert ctrl.loop.refs.dropped['stamp_too_old'] > 50
    assert all(tq == (0.0, 0.0, 0.0) for _, tq in feed.torques)


def test_a_reference_on_a_zero_based_clock_is_refused(ros):
    ctrl = ros.add(ControllerNode(context=ros.context))
    feed = Feeder(ros, ref_offset_ns=0)
    feed.ref_offset_ns = -feed.node.get_clock().now().nanoseconds  # stamps near t = 0
    ros.spin(10.0, until=lambda: ctrl.loop.refs.dropped['stamp_too_old'] > 50)
    assert ctrl.loop.refs.dropped['stamp_too_old'] > 50
    assert all(tq == (0.0, 0.0, 0.0) for _, tq in feed.torques)


def test_the_controller_leaves_zero_torque_when_it_stops(ros):
    ctrl = ros.add(ControllerNode(context=ros.context, parameter_overrides=[
        Parameter('use_observer', value=False)]))
    feed = Feeder(ros)
    assert ros.spin(10.0, until=feed.flying)
    before = len(feed.torques)
    _stop(ctrl)                     # what main() runs on SIGINT / SIGTERM / shutdown
    ros.spin(5.0, until=lambda: (0.0, 0.0, 0.0) in [tq for _, tq in feed.torques[before:]])
    stop_index = len(feed.torques)
    assert (0.0, 0.0, 0.0) in [tq for _, tq in feed.torques[before:]]
    ctrl.trigger_deactivate()
    ros.spin(5.0, until=lambda: feed.torques[-1][1] == (0.0, 0.0, 0.0))
    ros.spin(0.1)  # and nothing but zero after it
    assert feed.torques[-1][1] == (0.0, 0.0, 0.0) and len(feed.torques) >= stop_index


def test_the_plant_zeroes_its_input_when_commands_stop(ros):
    plant = ros.add(PlantNode(context=ros.context, parameter_overrides=[
        Parameter('disturbance.enabled', value=False)]))
    ctrl = ros.add(ControllerNode(context=ros.context))
    ros.add(ReferenceNode(context=ros.context, parameter_overrides=HOLD))
    assert ros.spin(10.0, until=lambda: plant.commands > 50 and np.max(np.abs(plant.u)) > 0.0)
    ros.executor.remove_node(ctrl)  # the controller dies without a word (SIGKILL):
    ctrl._stop_loop()  # no callback and no tick of it runs any more
    start = time.monotonic()
    # The commands it published last may still be in the plant's queue (the executor was
    # not spinning): taken late, they fly once more, and the timeout comes again after them.
    ros.spin(5.0, until=lambda: plant.command_timeouts >= 1 and plant.u == (0.0, 0.0, 0.0))
    assert time.monotonic() - start < 0.5
    n = plant.commands
    ros.spin(0.2)
    assert plant.u == (0.0, 0.0, 0.0) and plant.commands == n and plant.command_timeouts >= 1
    ros.executor.add_node(ctrl)


def test_node_options_take_effect_live_and_diagnostics_carry_the_namespace(ros):
    # A command limit: the identification amplitude is a fraction of it (refused without).
    ctrl = ros.add(ControllerNode(context=ros.context, namespace='uav7', parameter_overrides=[
        Parameter('gains', value='manual'), Parameter('command_limit', value=[30.0] * 3)]))
    names = []
    ros.node('diag').create_subscription(
        DiagnosticArray, '/diagnostics', lambda msg: names.extend(s.name for s in msg.status), 10)

    def rec():
        return ctrl.loop.recovery.controller.gains

    def exc():
        return ctrl.loop.excitation

    live = [('state_timeout', 2.0, lambda: ctrl.loop.options.state_timeout == 2.0),
            ('reference_timeout', 0.5, lambda: ctrl.loop.options.reference_timeout == 0.5),
            ('max_rate', 20.0, lambda: ctrl.loop.gate.max_rate == 20.0),
            ('stamp_tolerance', 0.25, lambda: ctrl.loop.gate.stamp_tolerance_ns == 250_000_000),
            ('imu_window', 0.004, lambda: ctrl.loop.options.imu_window == 0.004),
            ('warm_restart', 0.2, lambda: ctrl.loop.options.warm_restart == 0.2),
            ('stability_check.delay', 0.0, lambda: ctrl.opts['stability_check.delay'] == 0.0),
            ('stability_check.inertia_ratio', [0.8, 1.25],
             lambda: ctrl.opts['stability_check.inertia_ratio'] == (0.8, 1.25)),
            ('stability_check.plant', 'euler',
             lambda: ctrl.opts['stability_check.plant'] == 'euler'),
            ('recovery.enabled', False, lambda: not ctrl.loop.options.recovery_enabled),
            ('recovery.enter_angle', 1.2, lambda: rec().enter_angle == 1.2),
            ('recovery.enter_rate', 20.0, lambda: rec().enter_rate == 20.0),
            ('recovery.exit_angle', 0.3, lambda: rec().exit_angle == 0.3),
            ('recovery.exit_rate', 2.0, lambda: rec().exit_rate == 2.0),
            ('recovery.max_rate', 3.0, lambda: rec().max_rate == 3.0),
            ('recovery.rate_gain', 12.0, lambda: ctrl.loop.recovery.controller.rate_gain == 12.0),
            ('recovery.integrator_fraction', 0.5, lambda: rec().integrator_fraction == 0.5),
            ('sysid.duration', 5.0, lambda: exc().spec.duration == 5.0),
            ('sysid.axes', [True, False, True], lambda: exc().spec.axes == (True, False, True)),
            ('sysid.bit_time', 0.02, lambda: exc().bit_time == 0.02),
            ('sysid.start_delay', 30.0, lambda: exc().spec.start_delay == 30.0),
            ('sysid.abort_error', 0.3, lambda: exc().spec.abort_error == 0.3),
            ('sysid.amplitude', 0.05, lambda: exc().state == 'armed'),  # a new run, armed
            # read by dtdo_controller/apply_tuned at each request
            ('tune.file', 'tuned.yaml', lambda: ctrl.opts['tune.file'] == 'tuned.yaml'),
            ('tune.test_window', 2.0, lambda: ctrl.opts['tune.test_window'] == 2.0),
            ('tune.revert_error', 0.05, lambda: ctrl.opts['tune.revert_error'] == 0.05)]
    for name, value, check in live:
        result = ctrl.set_parameters([Parameter(name, value=value)])[0]
        assert result.successful and check(), name
    # Every node option is in the list above (autostart and thread_priority are read-only).
    assert {n for n, _, _ in live} == {p.name for p in CONTROLLER_NODE_PARAMETERS} - {
        'autostart', 'thread_priority'}
    bad = ctrl.set_parameters([Parameter('recovery.exit_angle', value=2.0)])[0]
    assert not bad.successful and 'expected below recovery.enter_angle' in bad.reason
    assert ctrl.loop.recovery.controller.gains.exit_angle == 0.3
    assert not ctrl.set_parameters([Parameter('autostart', value=False)])[0].successful
    assert not ctrl.set_parameters([Parameter('thread_priority', value=10)])[0].successful
    ros.spin(1.5, until=lambda: names)
    assert '/uav7/dtdo_controller: control loop' in names


@pytest.mark.parametrize('executable,sig', [
    ('controller', signal.SIGINT),
    ('controller', signal.SIGTERM),
    ('quad_plant_sim', signal.SIGINT),
    ('quad_plant_sim', signal.SIGTERM),
])
def test_nodes_stop_cleanly_on_sigint_and_sigterm(executable, sig):
    # Before: a KeyboardInterrupt inside a timer callback logged "[FATAL] Exception in
    # 'timers' callback" and the process sometimes exited 1.
    import rclpy
    from rclpy.context import Context

    domain = 180 + os.getpid() % 20
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    name = 'dtdo_controller' if executable == 'controller' else 'quad_plant_sim'
    ctx = Context()
    rclpy.init(context=ctx, domain_id=domain)
    probe = rclpy.create_node('shutdown_probe', context=ctx)
    try:
        for i in range(3):
            # A name of its own per process: the graph still lists the previous process's node
            # for a while, and a signal sent while the new one is still importing (a loaded
            # machine: a core kept busy) found no handler yet (exit -15, or a SIGINT lost).
            unique = f'{name}_{i}'
            proc = subprocess.Popen([*NODE_COMMAND, executable, '--ros-args', '-r',
                                     f'__node:={unique}'], env=env, text=True,
                                    stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
            end = time.monotonic() + 60.0  # a fresh venv compiles its imports first
            while unique not in probe.get_node_names() and time.monotonic() < end:
                time.sleep(0.1)
            assert unique in probe.get_node_names(), f'{unique} did not come up'
            time.sleep(1.0)  # running: timers firing at 100 Hz / 1 kHz
            proc.send_signal(sig)
            try:
                out, _ = proc.communicate(timeout=20)
            except subprocess.TimeoutExpired:  # never leave it flying into the next tests
                proc.kill()
                raise
            assert proc.returncode == 0, out
            assert 'FATAL' not in out and 'Traceback' not in out, out
    finally:
        probe.destroy_node()
        rclpy.try_shutdown(context=ctx)


@pytest.mark.parametrize('executable', ['controller', 'quad_plant_sim', 'recorder'])
@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM], ids=lambda s: s.name)
def test_a_signal_while_the_node_still_imports_stops_it_cleanly(executable, sig, tmp_path):
    # Before: the process inherited SIGINT ignored (as a background job of a script does, and
    # so every process of a backgrounded test run), a SIGINT during the imports was lost, and
    # the node then flew on (13 minutes, until a second SIGINT). A SIGTERM there killed it
    # (-15) with no zero torque published.
    env = dict(os.environ, ROS_DOMAIN_ID=str(200 + os.getpid() % 20),
               ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    ignore_sigint = ('import os, signal, sys; signal.signal(signal.SIGINT, signal.SIG_IGN); '
                     'os.execv(sys.executable, sys.argv[1:])')
    bag = ['--ros-args', '-p', f'output:={tmp_path / "bag"}'] if executable == 'recorder' else []
    proc = subprocess.Popen([sys.executable, '-c', ignore_sigint, *NODE_COMMAND, executable,
                             *bag], cwd=tmp_path, env=env, text=True,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    # Signal it mid-import: once rclpy's extension is mapped, and long before a node exists.
    end = time.monotonic() + 30.0
    while proc.poll() is None and time.monotonic() < end and \
            '_rclpy_pybind11' not in open(f'/proc/{proc.pid}/maps', encoding='utf-8').read():
        time.sleep(0.002)
    proc.send_signal(sig)
    try:
        out, _ = proc.communicate(timeout=30)
    except subprocess.TimeoutExpired:
        proc.kill()
        pytest.fail(f'{executable} ignored an early {sig.name} and kept running')
    assert proc.returncode == 0, out
    assert 'Traceback' not in out and 'FATAL' not in out, out
    assert out == '', out  # it stopped before it built the node: not one line logged


def test_every_node_executable_takes_the_signals_before_its_imports():
    from importlib.metadata import entry_points

    scripts = {e.name: e.value for e in entry_points(group='console_scripts')
               if e.value.startswith('dtdo_attitude.')}
    for name in NODE_MODULES:
        assert scripts[name] == f'dtdo_attitude.ros.entry:{name}', scripts


def test_parameters_set_one_by_one_are_checked_together_before_a_tick_applies_them(ros):
    # Found by the soak: a1 = 0.02 then zeta = 0.2 in one set_parameters call were each checked
    # against the other's old value, both accepted, and a later change flew the pair (spectral
    # radius 1.36 with the 0.2 T0 check delay) unchecked: the vehicle was lost. Today's pair:
    # a1 = -0.4 and zeta = -0.4 are each stable with the other at -0.7, together they are not
    # (radius 1.072 at 0.67 x the model's inertia, the end of stability_check.inertia_ratio).
    ctrl = ros.add(ControllerNode(context=ros.context, parameter_overrides=MANUAL))

    def gains():
        return ctrl.loop.controller.gains
    ros.spin(0.05)
    results = ctrl.set_parameters([Parameter('a1', value=[-0.4] * 3),
                                   Parameter('zeta', value=[-0.4] * 3)])
    assert results[0].successful and not results[1].successful
    assert 'spectral radius 1.072 >= 1' in results[1].reason
    ros.spin(5.0, until=lambda: ctrl.loop.controller.gains.a1 == (-0.4,) * 3)  # a tick applies it
    assert gains().a1 == (-0.4,) * 3 and gains().zeta == (-0.7,) * 3
    assert tuple(ctrl.get_parameter('zeta').value) == (-0.7,) * 3


def test_a_gain_pair_set_atomically_is_refused_whole(ros):
    # set_parameters above applies the half that passed; set_parameters_atomically (the
    # service of the same name) checks the pair once and applies all of it or nothing. The
    # soak now sets its pairs this way: "refused a1+zeta" had left a1 = 0.02 flying.
    ctrl = ros.add(ControllerNode(context=ros.context, parameter_overrides=MANUAL))

    def gains():
        return ctrl.loop.controller.gains
    ros.spin(0.05)
    result = ctrl.set_parameters_atomically([Parameter('a1', value=[-0.4] * 3),
                                             Parameter('zeta', value=[-0.4] * 3)])
    assert not result.successful and 'spectral radius 1.072 >= 1' in result.reason
    ros.spin(0.05)
    assert gains().a1 == (-0.7,) * 3 and gains().zeta == (-0.7,) * 3
    assert tuple(ctrl.get_parameter('a1').value) == (-0.7,) * 3
    ok = ctrl.set_parameters_atomically([Parameter('a1', value=[-0.6] * 3),
                                         Parameter('zeta', value=[-0.6] * 3)])
    assert ok.successful
    ros.spin(5.0, until=lambda: ctrl.loop.controller.gains.zeta == (-0.6,) * 3)
    assert gains().a1 == (-0.6,) * 3 and gains().zeta == (-0.6,) * 3
    # Each check ran on the loop's thread; /diagnostics says how many and the longest.
    count, longest = ctrl.checks
    assert count == 2 and 0.0 < longest < 10.0


def _fifo_allowed():
    probe = 'import os; os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(10))'
    return subprocess.run([sys.executable, '-c', probe], capture_output=True).returncode == 0


def _policy(pid, tid):
    # /proc/PID/task/TID/stat: field 40 is rt_priority, 41 the policy (1 = SCHED_FIFO).
    with open(f'/proc/{pid}/task/{tid}/stat', encoding='utf-8') as f:
        fields = f.read().rsplit(')', 1)[1].split()
    return int(fields[38]), int(fields[37])


def test_thread_priority_puts_every_controller_thread_under_fifo_or_says_why_not():
    # ros2_control's controller manager runs its loop SCHED_FIFO at 50; the soak's tick p99
    # sat on the machine's floor at normal priority (README, the soak's row).
    import rclpy
    from rclpy.context import Context

    domain = 220 + os.getpid() % 10
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    ctx = Context()
    rclpy.init(context=ctx, domain_id=domain)
    probe = rclpy.create_node('priority_probe', context=ctx)
    proc = subprocess.Popen([*NODE_COMMAND, 'controller', '--ros-args', '-p',
                             'thread_priority:=10'], env=env, text=True,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    try:
        end = time.monotonic() + 60.0
        while 'dtdo_controller' not in probe.get_node_names() and time.monotonic() < end:
            time.sleep(0.1)
        # Spinning: the priority is set once the executor exists (seconds on a busy machine).
        wanted = (1, 10) if _fifo_allowed() else (0, 0)
        end = time.monotonic() + 30.0
        while True:
            threads = [(t, _policy(proc.pid, t)) for t in os.listdir(f'/proc/{proc.pid}/task')]
            if all(p == wanted for _, p in threads) or time.monotonic() > end:
                break
            time.sleep(0.2)
        if wanted == (0, 0):
            time.sleep(2.0)  # and the refusal logged
        proc.send_signal(signal.SIGINT)
        out, _ = proc.communicate(timeout=20)
    finally:
        if proc.poll() is None:
            proc.kill()
        probe.destroy_node()
        rclpy.try_shutdown(context=ctx)
    assert proc.returncode == 0, out
    assert 'configured: accepted: spectral radius' in out, out  # the start-up check, logged
    if _fifo_allowed():
        assert len(threads) > 5 and all(p == (1, 10) for _, p in threads), threads
        assert 'every thread runs SCHED_FIFO at priority 10' in out, out
    else:
        assert all(p[0] == 0 for _, p in threads), threads
        assert 'thread_priority 10: SCHED_FIFO refused' in out, out


def test_a_refused_priority_changes_no_thread_and_names_the_way_to_allow_it(monkeypatch):
    from dtdo_attitude.ros.spinning import set_fifo_priority

    calls = []

    def refuse(tid, policy, param):
        calls.append((tid, policy))
        if policy == os.SCHED_FIFO:
            raise PermissionError(1, 'Operation not permitted')

    monkeypatch.setattr(os, 'sched_setscheduler', refuse)
    reason = set_fifo_priority(50)
    assert reason.startswith('thread_priority 50: SCHED_FIFO refused (PermissionError')
    assert 'rtprio' in reason and 'normal priority' in reason
    # Each thread's FIFO attempt is undone: every thread is put back to SCHED_OTHER.
    assert {p for _, p in calls[1:]} == {os.SCHED_OTHER}
    assert len(calls) == 1 + len(os.listdir('/proc/self/task'))


def test_the_nodes_keep_blas_to_one_thread_unless_the_user_chose():
    from dtdo_attitude.ros.entry import BLAS_THREADS, single_threaded_blas

    env = {'OMP_NUM_THREADS': '4'}
    single_threaded_blas(env)
    assert env == {**{v: '1' for v in BLAS_THREADS}, 'OMP_NUM_THREADS': '4'}
