"""
ROS benchmarks: the closed loop across processes, and the recorder's overhead.

``dtdo bench ros`` starts the controller in one process and plant + reference
in another (as ``ros2 run`` would), on a private domain, and reads the
controller's own figures from its ``/diagnostics`` (period, missed ticks,
Imu-stamp-to-publish latency, CPU per tick) after ``seconds``.
``dtdo bench recorder`` adds a recorder process and measures its CPU share
and drops. These print measurements; nothing asserts them.
"""

import ctypes
import json
import os
import random
import signal
import subprocess
import sys
import tempfile
import time

from .entry import NODE_COMMAND

_FLOOR = ('import json, sys\n'
          'from dtdo_attitude.bench.perf import sleep_loop_jitter\n'
          'print(json.dumps(sleep_loop_jitter(float(sys.argv[1]))))\n')
ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def _env(domain):
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    env['PYTHONPATH'] = ROOT + os.pathsep + env.get('PYTHONPATH', '')
    return env


def die_with_parent():
    """
    ``preexec_fn``: the child gets SIGTERM when this process dies (Linux), even by SIGKILL.

    A benchmark or soak stopped by a timeout left its nodes flying on their domain,
    and a later run on that domain counted their torques as its own.
    """
    try:
        ctypes.CDLL('libc.so.6', use_errno=True).prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass


def popen(args, **kwargs):
    """``subprocess.Popen`` of a child that does not outlive this process."""
    return subprocess.Popen(args, preexec_fn=die_with_parent, **kwargs)


def _spawn(executable, domain, *ros_args, **popen_args):
    """Start a node executable as ``ros2 run`` does (``entry``: signals taken first)."""
    return popen([*NODE_COMMAND, executable, '--ros-args', *ros_args],
                 env=_env(domain),
                 stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, **popen_args)


def _cpu_seconds(pid):
    with open(f'/proc/{pid}/stat', encoding='ascii') as fh:
        fields = fh.read().rsplit(')', 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')


def _plant_and_reference(domain):
    code = ('from dtdo_attitude.ros.spinning import run\n'
            'from rclpy.node import Node\n'
            'from dtdo_attitude.ros.plant_node import PlantNode\n'
            'from dtdo_attitude.ros.reference_node import ReferenceNode\n'
            'import rclpy\n'
            'from rclpy.experimental import EventsExecutor\n'
            'rclpy.init()\n'
            'ex = EventsExecutor()\n'
            'nodes = [PlantNode(), ReferenceNode()]\n'
            '[ex.add_node(n) for n in nodes]\n'
            'try:\n'
            '    while rclpy.ok():\n'
            '        ex.spin_once(timeout_sec=0.1)\n'
            'except KeyboardInterrupt:\n'
            '    pass\n'
            'finally:\n'
            '    [n.destroy_node() for n in nodes]\n')
    return popen([sys.executable, '-c', code, '--ros-args', '-p', 'fault.onset_time:=10.0'],
                 env=_env(domain), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)


def _last_status(seconds, domain, name):
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.context import Context
    from rclpy.experimental import EventsExecutor

    ctx = Context()
    rclpy.init(context=ctx, domain_id=domain)
    node = rclpy.create_node('bench_probe', context=ctx)
    latest = {}

    def on_diag(msg):
        for st in msg.status:
            if st.name.split(": ")[0].lstrip("/").endswith(name):
                latest.update({kv.key: kv.value for kv in st.values})

    node.create_subscription(DiagnosticArray, '/diagnostics', on_diag, 10)
    ex = EventsExecutor(context=ctx)
    ex.add_node(node)
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        ex.spin_once(timeout_sec=0.1)
    node.destroy_node()
    rclpy.try_shutdown(context=ctx)
    return latest


def interrupt(procs, timeout=10.0):
    """SIGINT each process, then wait for it (SIGKILL after ``timeout``); return the exit codes."""
    for p in procs:
        p.send_signal(signal.SIGINT)
    codes = []
    for p in procs:
        try:
            codes.append(p.wait(timeout))
        except subprocess.TimeoutExpired:
            p.kill()
            codes.append('killed')
    return codes


def _stop(*procs):
    for p in procs:
        if p.poll() is None:
            p.send_signal(signal.SIGINT)
    out = []
    for p in procs:
        try:
            text, _ = p.communicate(timeout=20)
        except subprocess.TimeoutExpired:
            p.kill()
            text, _ = p.communicate()
        out.append(text or '')
    return out


def run_ros_bench(seconds=60.0):
    """Return the controller's loop figures after ``seconds`` of closed loop."""
    domain = random.randint(150, 220)
    plant = _plant_and_reference(domain)
    ctrl = _spawn('controller', domain)
    floor = None
    try:
        time.sleep(2.0)  # start-up and discovery, not measured
        cpu0 = _cpu_seconds(ctrl.pid)
        floor = _floor_process(seconds, domain)
        status = _last_status(seconds, domain, 'dtdo_controller')
        cpu = _cpu_seconds(ctrl.pid) - cpu0
    finally:
        _stop(ctrl, plant)
        floor = _floor(floor)
    keys = ('ticks', 'missed_ticks', 'period_p50_ms', 'period_p99_ms', 'period_max_ms',
            'latency_p50_ms', 'latency_p99_ms', 'cpu_per_tick_p50_us', 'cpu_per_tick_p99_us',
            'imu_dropped', 'stale_events')
    out = {k: status.get(k) for k in keys}
    out['controller_process_cpu_share'] = round(cpu / seconds, 4)
    out['seconds'] = seconds
    out['machine_floor'] = floor  # a bare sleep loop's periods over the same seconds
    return out


def _floor_process(seconds, domain):
    """Start the machine's timing floor (a bare 100 Hz sleep loop) in its own process."""
    return popen([sys.executable, '-c', _FLOOR, str(seconds)], env=_env(domain),
                 stdout=subprocess.PIPE, text=True)


def _floor(proc):
    """Return the sleep loop's figures (it ends on its own); None if it failed."""
    if proc is None:  # never started
        return None
    try:
        out, _ = proc.communicate(timeout=15.0)
        return json.loads(out)
    except (subprocess.TimeoutExpired, ValueError):
        proc.kill()
        proc.communicate()
        return None


def run_recorder_bench(seconds=60.0):
    """Return the recorder's CPU share and drops at the demo's message rates."""
    domain = random.randint(150, 220)
    folder = tempfile.mkdtemp(prefix='dtdo_bench_')
    plant = _plant_and_reference(domain)
    ctrl = _spawn('controller', domain)
    rec = _spawn('recorder', domain, '-p',
                 f'output:={os.path.join(folder, "bag")}')
    try:
        time.sleep(2.0)
        cpu0 = _cpu_seconds(rec.pid)
        t0 = time.monotonic()
        time.sleep(seconds)
        cpu = _cpu_seconds(rec.pid) - cpu0
        wall = time.monotonic() - t0
    finally:
        rec_out, _, _ = _stop(rec, ctrl, plant)
    line = next((ln for ln in rec_out.splitlines() if 'messages written' in ln), '')
    size = sum(os.path.getsize(os.path.join(folder, 'bag', f))
               for f in os.listdir(os.path.join(folder, 'bag')))
    return {'recorder_cpu_share': round(cpu / wall, 4), 'seconds': seconds,
            'summary': line.split(']: ', 1)[-1], 'bag_bytes': size, 'bag': folder}


AIRFRAME_FAULT = ('-p', 'fault.type:=additive', '-p', 'fault.relative:=true',
                  '-p', 'fault.magnitude:=[0.1,0.1,0.1]', '-p', 'fault.onset_time:=5.0',
                  '-p', 'fault.time_constant:=0.2', '-p', 'disturbance.enabled:=false')
AIRFRAME_WAVE = ('-p', 'reference.type:=wave', '-p', 'reference.amplitude:=[0.2,0.2,0.5]',
                 '-p', 'reference.frequencies:=[0.5,0.35]')


_SLEEP_1KHZ = ('import sys\n'
               'from dtdo_attitude.bench.perf import sleep_loop_jitter\n'
               'sleep_loop_jitter(float(sys.argv[1]), period=0.001)\n')


def run_plant_cpu_bench(airframe='crazyflie', seconds=10.0, imu_rates=(1000.0, 500.0, 250.0),
                        repeats=2, warmup=5.0):
    """
    Return ``quad_plant_sim``'s CPU share (of one core) per Imu rate, over 1 kHz physics.

    The plant runs alone in its own process with the airframe file as ``--params-file``,
    as ``ros2 run`` starts it; after ``warmup`` seconds its user + system CPU time is
    read from /proc over ``seconds``. The rates alternate, ``repeats`` rounds. Beside
    them, the CPU of a bare 1 kHz ``time.sleep`` loop: what a thousand wake-ups a second
    cost this machine before any work.
    """
    path = os.path.join(ROOT, 'config', 'airframes', f'{airframe}.yaml')
    shares = {rate: [] for rate in imu_rates}
    floor = []
    for k in range(repeats):
        for rate in imu_rates:
            proc = _spawn('quad_plant_sim', 150 + random.randrange(40), '--params-file', path,
                          '-p', f'imu_rate:={rate}')
            try:
                time.sleep(warmup)
                c0, t0 = _cpu_seconds(proc.pid), time.monotonic()
                time.sleep(seconds)
                shares[rate].append((_cpu_seconds(proc.pid) - c0) / (time.monotonic() - t0))
            finally:
                _stop(proc)
        # Measured after the same warm-up: its imports (numpy) are no part of a wake-up's cost.
        sleeper = popen([sys.executable, '-c', _SLEEP_1KHZ,
                        str(warmup + seconds + 1.0)], env=_env(0))
        time.sleep(warmup)
        c0, t0 = _cpu_seconds(sleeper.pid), time.monotonic()
        time.sleep(seconds)
        floor.append((_cpu_seconds(sleeper.pid) - c0) / (time.monotonic() - t0))
        sleeper.wait()
    pct = (lambda xs: [round(100.0 * x, 1) for x in xs])
    return {'airframe': airframe, 'physics_rate_hz': 1000.0, 'seconds': seconds,
            'cpu_percent_by_imu_rate': {f'{rate:g}': pct(v) for rate, v in shares.items()},
            'sleep_loop_1khz_cpu_percent': pct(floor)}


def fly_stack(domain, plant_args, controller_args, reference_args=AIRFRAME_WAVE,
              seconds=12.0, sim_time=False, after_fault=None):
    """
    Fly ``quad_plant_sim``, ``controller`` and ``reference``, each its own process, in real time.

    A probe records the plant's true attitude (``quad_plant_sim/attitude``), the
    reference and the plant's diagnostics. Returns ``since_fault`` (s from the
    fault's onset stamp, which the plant's diagnostics give; from the first
    reference without a fault) and ``error`` (the true tracking error at each truth
    stamp: :func:`~dtdo_attitude.analysis.metrics.truth_error`), the rotor
    saturations and the exit codes on SIGINT.

    ``sim_time``: the plant is the time source (``publish_clock``, lockstep), the
    controller and the reference run on ``use_sim_time``. The flight ends after
    ``seconds`` of wall time, or once the truth is ``after_fault`` s past the onset.
    """
    import numpy as np
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from geometry_msgs.msg import Vector3Stamped
    from rclpy.context import Context
    from rclpy.experimental import EventsExecutor

    from . import messages as m
    from ..analysis.metrics import truth_error

    sim = ('-p', 'use_sim_time:=true') if sim_time else ()
    procs = [popen([*NODE_COMMAND, executable, '--ros-args', *args], env=_env(domain),
                   stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
             for executable, args in (
                 ('quad_plant_sim', (*plant_args, '-p', 'publish_clock:=true') if sim_time
                  else plant_args),
                 ('controller', (*controller_args, *sim)),
                 ('reference', (*reference_args, *sim)))]
    ctx = Context()
    rclpy.init(context=ctx, domain_id=domain)
    node = rclpy.create_node('truth_probe', context=ctx)
    truth, refs, plant = [], [], {'onset': None, 'saturations': 0}

    def stamp(msg):
        return msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec

    def on_diag(msg):
        for st in msg.status:
            if st.name.endswith('quad_plant_sim: plant'):
                values = {kv.key: kv.value for kv in st.values}
                if values.get('fault.onset_stamp', 'n/a') != 'n/a':
                    plant['onset'] = float(values['fault.onset_stamp'])
                plant['saturations'] = int(values.get('rotor_saturations', 0))

    node.create_subscription(Vector3Stamped, 'quad_plant_sim/attitude', lambda msg: truth.append(
        (stamp(msg), *m.vector3_values(msg))), 100)
    node.create_subscription(Vector3Stamped, 'attitude_reference', lambda msg: refs.append(
        (stamp(msg), *m.vector3_values(msg))), 100)
    node.create_subscription(DiagnosticArray, '/diagnostics', on_diag, 10)
    executor = EventsExecutor(context=ctx)
    executor.add_node(node)
    end = time.monotonic() + seconds

    def done():
        return (after_fault is not None and plant['onset'] is not None and truth
                and truth[-1][0] >= plant['onset'] + after_fault)

    try:
        while time.monotonic() < end and not done():
            executor.spin_once(timeout_sec=0.01)
    finally:
        codes = interrupt(procs)
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)
    tr, rf = np.array(truth).reshape(-1, 4), np.array(refs).reshape(-1, 4)
    t, error = truth_error(tr[:, 0], tr[:, 1:], rf[:, 0], rf[:, 1:])
    origin = plant['onset'] if plant['onset'] is not None else (rf[0, 0] if len(rf) else 0.0)
    return {'since_fault': t - origin, 'error': error, 'fault_seen': plant['onset'] is not None,
            'rotor_saturations': plant['saturations'], 'exit_codes': codes}


def record_flight(domain, output, plant_args, controller_args, reference_args=('-p',
                  'reference.type:=step', '-p', 'reference.amplitude:=[0.0, 0.0, 0.0]'),
                  seconds=24.0, startup=120.0, sim_time=False, wall_limit=900.0):
    """
    Fly the plant, controller and reference with a recorder; return the exit codes.

    Each node is its own process; the flight lasts ``seconds`` from the first
    ``torque_command`` (four Python processes starting on two busy cores took
    10 s to get there; a fixed span from their start lost the last axis' excitation),
    waiting up to ``startup`` s for it. The bag is ``output``. With ``-p
    sysid.amplitude:=...`` among ``controller_args`` this is the flight ``dtdo
    identify`` reads. The recorder starts first, so the bag holds the controller's
    parameters from its start.

    ``sim_time``: the plant is the time source (``publish_clock``, lockstep) and every
    other node, the recorder included, runs on ``use_sim_time``; ``seconds`` are then
    simulated, counted on the commands' stamps, for at most ``wall_limit`` s of wall time.
    """
    sim = ('-p', 'use_sim_time:=true') if sim_time else ()
    recorder = popen([*NODE_COMMAND, 'recorder', '--ros-args', '-p', f'output:={output}', *sim],
                     env=_env(domain), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    time.sleep(2.0)
    clock = ('-p', 'publish_clock:=true') if sim_time else ()
    procs = [popen([*NODE_COMMAND, executable, '--ros-args', *args], env=_env(domain),
                   stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
             for executable, args in (('quad_plant_sim', (*plant_args, *clock)),
                                      ('controller', (*controller_args, *sim)),
                                      ('reference', (*reference_args, *sim)))]
    try:
        if sim_time:
            _first_command(domain, startup, span=seconds, limit=wall_limit)
        else:
            _first_command(domain, startup)
            time.sleep(seconds)
    finally:
        codes = interrupt(procs)
        codes.append(interrupt([recorder], timeout=30.0)[0])
    return codes


def _first_command(domain, timeout, span=0.0, limit=0.0):
    """
    Return once a ``torque_command`` is seen on ``domain`` (or after ``timeout`` s).

    With ``span`` > 0, return once the commands' stamps span ``span`` s from the
    first (simulated time, however slowly it runs), or after ``limit`` s more.
    """
    import rclpy
    from geometry_msgs.msg import WrenchStamped
    from rclpy.context import Context
    from rclpy.experimental import EventsExecutor

    from . import messages as m

    ctx = Context()
    rclpy.init(context=ctx, domain_id=domain)
    node = rclpy.create_node('first_command_probe', context=ctx)
    stamps = []
    node.create_subscription(WrenchStamped, 'torque_command', lambda msg: stamps.append(
        msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec), m.RELIABLE_QOS)
    executor = EventsExecutor(context=ctx)
    executor.add_node(node)
    end = time.monotonic() + timeout
    try:
        while not stamps and time.monotonic() < end:
            executor.spin_once(timeout_sec=0.05)
        end = time.monotonic() + limit
        while span > 0.0 and stamps and stamps[-1] - stamps[0] < span \
                and time.monotonic() < end:
            executor.spin_once(timeout_sec=0.05)
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)


def run_airframes_bench(airframes=('paper', 'hummingbird', 'px4_sih', 'crazyflie'),
                        seconds=12.0):
    """
    Fly each airframe with controller, ``quad_plant_sim`` and reference in separate processes.

    Both vehicle nodes read ``config/airframes/<name>.yaml`` through ``--params-file``;
    the plant's additive moment fault of 10% of each axis' authority rises from 5 s.
    Returns the post-fault RMS of the true tracking error (the plant's attitude against
    the reference, from 1 s after the fault's onset) per airframe, the rotor
    saturations and the exit codes on SIGINT.
    """
    import numpy as np

    out = {}
    for k, name in enumerate(airframes):
        path = os.path.join(ROOT, 'config', 'airframes', f'{name}.yaml')
        res = fly_stack(140 + random.randrange(40) + k, ('--params-file', path, *AIRFRAME_FAULT),
                        ('--params-file', path), seconds=seconds)
        e = res['error'][res['since_fault'] >= 1.0] if res['fault_seen'] else np.zeros((0, 3))
        out[name] = {'post_fault_rms': np.sqrt(np.mean(e * e, axis=0)).tolist() if len(e)
                     else None, 'samples': int(len(e)),
                     'rotor_saturations': res['rotor_saturations'],
                     'exit_codes': res['exit_codes']}
    return out


_FLOOD = '''
import sys, time
import rclpy
from geometry_msgs.msg import Vector3Stamped
from sensor_msgs.msg import Imu
from dtdo_attitude.ros import messages as m
rate, seconds = float(sys.argv[1]), float(sys.argv[2])
rclpy.init()
node = rclpy.create_node('imu_flood')
pub_imu = node.create_publisher(Imu, 'imu', m.SENSOR_QOS)
pub_ref = node.create_publisher(Vector3Stamped, 'attitude_reference', m.RELIABLE_QOS)
clock, msg = node.get_clock(), m.euler_imu_message(node.get_clock().now().to_msg(),
                                                   (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
sent, start = 0, time.monotonic()
next_ref = start
try:
    while time.monotonic() - start < seconds:
        now = time.monotonic()
        if now >= next_ref:
            pub_ref.publish(m.vector3_stamped(clock.now().to_msg(), (0.0, 0.0, 0.0)))
            next_ref += 0.01
        due = start + sent / rate
        if now < due:
            time.sleep(max(due - now - 1e-4, 0.0))  # sleep, not spin: leave the core
            continue
        msg.header.stamp = clock.now().to_msg()
        pub_imu.publish(msg)
        sent += 1
except KeyboardInterrupt:
    pass
print(f'sent {sent} in {time.monotonic() - start:.3f} s')
'''


def run_flood_bench(rate_hz=10000.0, seconds=60.0, thread_priority=0):
    """
    Flood the controller's ``imu`` at ``rate_hz`` from another process; return its tick figures.

    A publisher process sends level Imu samples at ``rate_hz`` (busy-waiting on
    its own core) and a zero reference at 100 Hz; the controller runs as
    ``ros2 run`` would run it. The figures are the controller's own
    ``/diagnostics`` after ``seconds`` (counted from its first flying tick), the
    two processes' CPU shares, and the machine's timing floor over the same
    seconds (a bare 100 Hz sleep loop in a third process): a tick cannot be
    steadier than the machine lets a sleep be. ``thread_priority`` is the
    controller's parameter of that name (0: normal scheduling).
    """
    domain = random.randint(150, 220)
    ctrl = _spawn('controller', domain, '-p', f'thread_priority:={int(thread_priority)}')
    time.sleep(3.0)  # imports and discovery
    flood = popen([sys.executable, '-c', _FLOOD, str(rate_hz), str(seconds + 4.0)],
                  env=_env(domain), stdout=subprocess.PIPE,
                  stderr=subprocess.STDOUT, text=True)
    floor_proc = None
    try:
        time.sleep(2.0)
        cpu0 = _cpu_seconds(ctrl.pid), _cpu_seconds(flood.pid)
        floor_proc = _floor_process(seconds, domain)
        status = _last_status(seconds, domain, 'dtdo_controller')
        cpu = _cpu_seconds(ctrl.pid) - cpu0[0], _cpu_seconds(flood.pid) - cpu0[1]
        floor = _floor(floor_proc)
    finally:
        if floor_proc is not None and floor_proc.poll() is None:
            floor_proc.kill()
            floor_proc.communicate()
        _, sent = _stop(ctrl, flood)
    keys = ('ticks', 'missed_ticks', 'period_p50_ms', 'period_p99_ms', 'period_max_ms',
            'imu_received', 'imu_superseded', 'imu_accepted', 'imu_dropped',
            'cpu_per_tick_p50_us', 'cpu_per_tick_p99_us', 'latency_p99_ms',
            'tick_wake_late_max_ms', 'tick_step_max_ms')
    out = {k: status.get(k) for k in keys}
    out.update(rate_hz=rate_hz, seconds=seconds, thread_priority=status.get('thread_priority'),
               publisher=sent.strip().splitlines()[-1:],
               controller_process_cpu_share=round(cpu[0] / seconds, 4),
               publisher_process_cpu_share=round(cpu[1] / seconds, 4), machine_floor=floor)
    return out
