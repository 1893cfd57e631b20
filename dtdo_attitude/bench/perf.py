"""
Speed figures of the core: one controller step, and the offline simulator.

These are measurements, printed with percentiles; no test asserts them.
"""

import os
import time

import numpy as np

from ..params import scenario as sc
from ..core.controller import DtdoController, DtdoGains
from ..core.model import QuadModel
from ..sim.simulate import simulate
from ..core.types import AttitudeState, ReferencePreview


def controller_step_times(repeats=20000, discretization='zoh'):
    """Return per-call times (s) of :meth:`DtdoController.update` on varying states."""
    ctrl = DtdoController(QuadModel(), DtdoGains(discretization=discretization))
    rng = np.random.default_rng(1)
    states = [AttitudeState(tuple(rng.normal(0, 0.1, 3).tolist()),
                            tuple(rng.normal(0, 0.1, 3).tolist())) for _ in range(256)]
    ref = ReferencePreview(((0.1, 0.2, 0.0), (0.1, 0.2, 0.0), (0.1, 0.2, 0.0)))
    clock = time.perf_counter_ns
    out = np.empty(repeats)
    for i in range(repeats):
        s = states[i & 255]
        t = clock()
        ctrl.update(s, ref)
        out[i] = clock() - t
    return out * 1e-9


def run_core_bench(repeats=20000, sim_repeats=5):
    """Return the figures the README quotes (µs and real-time factors)."""
    step = controller_step_times(repeats)
    scen = sc.load('paper', {'plant': 'continuous', 'discretization': 'zoh'})
    walls = []
    for _ in range(sim_repeats):
        t = time.perf_counter()
        simulate(scen)
        walls.append(time.perf_counter() - t)
    walls = np.array(walls)
    return {
        'controller_step_us': {'p50': float(np.percentile(step, 50) * 1e6),
                               'p99': float(np.percentile(step, 99) * 1e6),
                               'samples': int(repeats)},
        'paper_30s_continuous_zoh': {'wall_s_median': float(np.median(walls)),
                                     'realtime_factor_median': float(scen.duration
                                                                     / np.median(walls)),
                                     'realtime_factor_min': float(scen.duration / walls.max()),
                                     'runs': int(sim_repeats)},
    }


def synthetic_bag(directory, minutes=10.0, source=None):
    """
    Write a bag of ``minutes`` at the demo's rates (1 kHz imu, 100 Hz others).

    Payloads are real messages taken from ``source`` (the fixture bag) and
    re-stamped; returns the message count.
    """
    import struct

    from mcap.reader import make_reader

    from ..bags.mcap_io import BagWriter, resolve_mcap

    src = resolve_mcap(source)
    samples, types = {}, {}
    with open(src, 'rb') as fh:
        for schema, channel, msg in make_reader(fh).iter_messages():
            if channel.topic == '/parameter_events' or channel.topic in samples:
                continue
            samples[channel.topic], types[channel.topic] = bytearray(msg.data), schema.name
    w = BagWriter(directory)
    for topic, type_name in types.items():
        w.add_topic(topic, type_name)
    t0 = 1_800_000_000 * 10 ** 9
    n = 0
    for k in range(int(minutes * 60_000)):
        t = t0 + k * 1_000_000
        every = ['/imu'] if '/imu' in samples else []
        if k % 10 == 0:
            every += [name for name in samples if name not in ('/imu', '/diagnostics')]
        if k % 1000 == 0 and '/diagnostics' in samples:
            every.append('/diagnostics')
        for topic in every:
            data = samples[topic]
            if types[topic] != 'std_msgs/msg/Int64MultiArray':
                struct.pack_into('<iI', data, 4, t // 10 ** 9, t % 10 ** 9)
            w.write(topic, data, t)
            n += 1
    w.close()
    return n


def run_analysis_bench(minutes=10.0, source=None, repeats=3):
    """Time ``analysis.load`` + ``compute_metrics`` on a synthetic bag of ``minutes``."""
    import shutil
    import tempfile

    from ..bags import analyze as analysis

    folder = tempfile.mkdtemp(prefix='dtdo_bench_')
    try:
        path = f'{folder}/bag'
        t = time.perf_counter()
        count = synthetic_bag(path, minutes, source)
        write = time.perf_counter() - t
        walls = []
        for _ in range(repeats):
            t = time.perf_counter()
            analysis.compute_metrics(analysis.load(path))
            walls.append(time.perf_counter() - t)
        size = sum(os.path.getsize(os.path.join(path, f)) for f in os.listdir(path))
    finally:
        shutil.rmtree(folder, ignore_errors=True)
    return {'minutes': minutes, 'messages': count, 'bag_bytes': size,
            'write_s': round(write, 2), 'analyze_s_median': round(float(np.median(walls)), 2),
            'analyze_s_max': round(max(walls), 2), 'repeats': repeats}


def _fixture_payload(source, topic='/imu'):
    """Return (schema name, CDR bytes) of the first ``topic`` message of bag ``source``."""
    from mcap.reader import make_reader

    from ..bags.mcap_io import resolve_mcap

    with open(resolve_mcap(source), 'rb') as fh:
        for schema, channel, msg in make_reader(fh).iter_messages(topics=[topic]):
            return schema.name, bytes(msg.data)
    raise ValueError(f'{source}: no {topic} message')


def imu_payload(frame='base_link'):
    """
    Return the CDR bytes of a default sensor_msgs/Imu with ``frame`` (no rclpy needed).

    Little-endian plain CDR: the 4-byte encapsulation header, the stamp, the frame string
    (length, bytes, NUL), padding to 8, then the 37 doubles of the message: all 0 but the
    orientation's w, 1 (geometry_msgs/Quaternion's default).
    """
    import struct

    text = frame.encode() + b'\x00'
    body = struct.pack('<iII', 0, 0, len(text)) + text
    body += b'\x00' * (-len(body) % 8)
    return b'\x00\x01\x00\x00' + body + struct.pack('<37d', 0.0, 0.0, 0.0, 1.0, *([0.0] * 33))


def run_bagwriter_bench(source=None, count=100_000, flush_every=1000):
    """
    Time this package's bag writer against ``rosbags.rosbag2.Writer`` (MCAP) per message.

    Both write ``count`` copies of one Imu payload (the first of bag ``source``, or
    :func:`imu_payload`), uncompressed; ours flushes (closes a chunk, refreshes
    metadata.yaml) every ``flush_every`` messages, as the recorder does every second at
    1 kHz.
    """
    import shutil
    import tempfile

    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    from ..bags.mcap_io import BagWriter

    type_name, data = _fixture_payload(source) if source else ('sensor_msgs/msg/Imu',
                                                               imu_payload())
    out = {'messages': count, 'payload_bytes': len(data)}
    for name in ('dtdo_attitude', 'rosbags'):
        folder = tempfile.mkdtemp(prefix='dtdo_bench_')
        path = os.path.join(folder, 'bag')
        try:
            t = time.perf_counter()
            if name == 'dtdo_attitude':
                w = BagWriter(path, compression='none')
                w.add_topic('/imu', type_name)
                for i in range(count):
                    w.write('/imu', data, i * 1000)
                    if i % flush_every == flush_every - 1:
                        w.flush()
                w.close()
            else:
                w = Writer(path, version=9, storage_plugin=StoragePlugin.MCAP)
                w.open()
                c = w.add_connection('/imu', type_name, typestore=get_typestore(Stores.ROS2_JAZZY))
                for i in range(count):
                    w.write(c, i * 1000, data)
                w.close()
            wall = time.perf_counter() - t
            size = sum(os.path.getsize(os.path.join(r, f)) for r, _, fs in os.walk(path)
                       for f in fs)
        finally:
            shutil.rmtree(folder, ignore_errors=True)
        out[name] = {'us_per_message': round(wall / count * 1e6, 2),
                     'messages_per_s': round(count / wall), 'bytes': size}
    out['rosbags_speedup'] = round(out['dtdo_attitude']['us_per_message']
                                   / out['rosbags']['us_per_message'], 2)
    return out


def run_rigid_bench(runs=10_000, duration=2.0, repeats=3, airframe='crazyflie'):
    """
    Time one 30 s rigid-body run (the airframe scenario) and the batch engine's throughput.

    The batch figure is the Monte Carlo engine in one process (``runs`` draws of
    ``duration`` s, one batch): 1 ms RK4 integration steps of one run per second.
    """
    from . import montecarlo as mc

    scen = sc.load('airframe', {'duration': 30.0}, airframe=airframe)
    simulate(scen)  # imports and caches warm
    walls = []
    for _ in range(repeats):
        t = time.perf_counter()
        simulate(scen)
        walls.append(time.perf_counter() - t)
    batch = mc.run('dtdo_default', runs=runs, duration=duration, batch_size=runs, workers=1,
                   airframe=airframe)
    return {'airframe': airframe,
            'run_30s_wall_s': {'min': round(min(walls), 3), 'median': round(
                float(np.median(walls)), 3), 'max': round(max(walls), 3), 'runs': repeats},
            'batch': {'runs': runs, 'duration_s': duration, 'wall_s': round(batch['wall_s'], 2),
                      'integration_steps_per_s': round(batch['integration_steps']
                                                       / batch['wall_s'])}}


def sleep_loop_jitter(seconds=10.0, period=0.01):
    """
    Return the period figures of a bare ``time.sleep`` loop: this machine's timing floor.

    The loop sleeps to absolute deadlines ``period`` apart and does nothing else, no
    ROS and no work, so its late wake-ups are the kernel's and the hypervisor's. A
    controller tick on the same machine cannot be steadier than this; the soak and
    ``dtdo bench ros`` report it beside the tick's figures.
    """
    n = max(2, int(seconds / period))
    stamps = np.empty(n)
    deadline = time.monotonic() + period
    for i in range(n):
        wait = deadline - time.monotonic()
        if wait > 0.0:
            time.sleep(wait)
        stamps[i] = time.monotonic()
        deadline += period
    d = np.diff(stamps)
    return {'period_ms': 1e3 * period, 'p50_ms': round(1e3 * float(np.percentile(d, 50)), 3),
            'p99_ms': round(1e3 * float(np.percentile(d, 99)), 3),
            'max_ms': round(1e3 * float(d.max()), 3),
            'late_over_1_5_periods': int(np.sum(d > 1.5 * period)), 'periods': int(d.size)}
