"""
``dtdo bench px4 --px4 DIR``: our controller and PX4's own fly PX4 SITL's SIH quadrotor.

``DIR`` holds a PX4 SITL build and a Micro XRCE-DDS Agent as ``docs/px4.md``
describes (``PX4-Autopilot/build/px4_sitl_sihlite/bin/px4``,
``agent-build/MicroXRCEAgent``). Each flight starts the agent and a fresh PX4
(``sihsim_quadx``, its parameters for arming without RC), sends offboard, then
arm, holds level while climbing to 2 m, then flies the airframe scenario's
reference (0.2 rad waves, yaw erf to 0.5 rad, around the heading PX4 started
with); 5 s later a rotor fault strikes (``ROTOR_FAULT``). Two flights:

- ``dtdo``: ``px4_bridge`` (``altitude_hold``) and ``controller``
  (``config/airframes/px4_sih.yaml``, ``config/px4/offboard.yaml`` and
  ``config/px4/sih.yaml``), each its
  own process, offboard
  ``thrust_and_torque``; offboard and arm through the bridge's services;
- ``px4``: PX4's attitude and rate controllers with its shipped gains, offboard
  ``attitude`` (:class:`~dtdo_attitude.ros.px4_native.NativePilot`), the same
  reference, altitude hold and fault: the native anchor.

Figures per flight: RMS and peak of PX4's own attitude estimate
(``vehicle_odometry``, what both pilots fly on) against the reference, from 1 s
after the fault; the same of SIH's ground truth at each odometry sample's
instant (``truth``, from PX4's own log: :mod:`~dtdo_attitude.bags.ulog`) and
the estimate's own error against it (``estimate_error``); the odometry's rate
and gaps; the acks; exit codes on SIGINT.
"""

import os
import shutil
import subprocess
import time

from ..core.euler import wrapped
from ..core.exceptions import ParameterError
from ..params.nodes import PX4_SIH_FILES

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
# Arming without RC needs NAV_RCL_ACT 0; PX4's offboard-loss action (COM_OBL_RC_ACT 0,
# position mode) then falls back to NAV_RCL_ACT without RC, and nothing happens: PX4 stayed
# in offboard with the signal lost (failsafe_flags said so). Hold (5) acts on its own.
# SDLOG_PROFILE 139: PX4's default log (131) and its system identification topics, so that
# vehicle_torque_setpoint and actuator_motors are logged at their full rate (docs/px4.md).
PX4_PARAMS = {'COM_RC_IN_MODE': '4', 'NAV_DLL_ACT': '0', 'NAV_RCL_ACT': '0',
              'COM_RCL_EXCEPT': '4', 'COM_DISARM_PRFLT': '-1', 'COM_OF_LOSS_T': '1.0',
              'COM_OBL_RC_ACT': '5', 'UXRCE_DDS_PTCFG': '2', 'SDLOG_PROFILE': '139'}
SCHEDULE = {'offboard': 1.5, 'arm': 2.5, 'wave': 10.0, 'fault': 15.0, 'end': 26.0}  # s
# PX4's allocator is told rotor 1 is twice as strong as the others (CA_ROTOR0_CT 6.5
# shipped): it gets half its share of the thrust, as a damaged propeller would give. Both
# pilots fly through that allocator. At SIH's hover it makes 0.28 / 0.28 / 0.028 N m
# (FLU), about the airframe scenario's 10% moment fault (0.28 / 0.28 / 0.020 N m).
ROTOR_FAULT = ('CA_ROTOR0_CT', 13.0)
# A command acts on the vehicle about this long after the odometry sample it answers: the
# offboard file's 30 ms model.input_delay and the sample's age (docs/px4.md). How much PX4's
# estimate moves off the truth in that time, no pilot flying the estimate can answer.
LOOP_S = 0.04

# SIH draws its Imu noise with fixed standard deviations (sih.cpp); tools/px4/
# sih_noise_scale.patch scales them from these variables, for experiments only (docs/px4.md)
NOISE_SCALES = {'gyro': 'SIH_GYRO_NOISE_SCALE', 'accel': 'SIH_ACCEL_NOISE_SCALE'}


def sih_noise_scale(environ=None):
    """
    Return ``{'gyro': s, 'accel': s}`` of a SIH patched to scale its noise, or ``{}``.

    Empty when neither variable is set (an unpatched SIH ignores them). A value
    that is not a number is refused with a ``ParameterError`` naming it.
    """
    environ = os.environ if environ is None else environ
    out = {}
    for key, name in NOISE_SCALES.items():
        if name in environ:
            try:
                out[key] = float(environ[name])
            except ValueError:
                raise ParameterError(f'{name}: expected a number, got {environ[name]!r}') \
                    from None
    return {k: out.get(k, 1.0) for k in NOISE_SCALES} if out else {}


def _env(domain):
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST',
               FASTDDS_BUILTIN_TRANSPORTS='UDPv4', RMW_IMPLEMENTATION='rmw_fastrtps_cpp')
    env['PYTHONPATH'] = ROOT + os.pathsep + env.get('PYTHONPATH', '')
    return env


def _start_px4(px4_dir, run_dir, env):
    """Start the agent and PX4 SIH; return their processes."""
    from .ros_bench import popen

    board = os.path.join(px4_dir, 'PX4-Autopilot', 'build', 'px4_sitl_sihlite')
    agent = os.path.join(px4_dir, 'agent-build', 'MicroXRCEAgent')
    for path in (os.path.join(board, 'bin', 'px4'), agent):
        if not os.path.exists(path):
            raise ParameterError(f'--px4: no {path} (build it as docs/px4.md says)')
    shutil.rmtree(run_dir, ignore_errors=True)
    shutil.copytree(os.path.join(board, 'rootfs'), os.path.join(run_dir, 'rootfs'))
    agent_env = dict(env, FASTRTPS_DEFAULT_PROFILES_FILE=os.path.join(
        ROOT, 'config', 'px4', 'agent_profile.xml'))
    procs = [popen([agent, 'udp4', '-p', '8888'], env=agent_env,
                   stdout=open(os.path.join(run_dir, 'agent.log'), 'w'),
                   stderr=subprocess.STDOUT)]
    px4_env = dict(env, PX4_SIMULATOR='sihsim', PX4_SIM_MODEL='sihsim_quadx',
                   **{f'PX4_PARAM_{k}': v for k, v in PX4_PARAMS.items()})
    procs.append(popen([os.path.join(board, 'bin', 'px4'), '-d', os.path.join(board, 'etc')],
                       cwd=os.path.join(run_dir, 'rootfs'), env=px4_env,
                       stdout=open(os.path.join(run_dir, 'px4.log'), 'w'),
                       stderr=subprocess.STDOUT))
    return procs


def _set_fault(board, rootfs):
    """Start ``px4-param set`` of the rotor fault on the running PX4; return the process."""
    from .ros_bench import popen

    name, value = ROTOR_FAULT
    return popen([os.path.join(board, 'bin', 'px4-param'), 'set', name, repr(value)],
                 cwd=rootfs, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)


def run_px4_bench(px4_dir, domain=77, boot=12.0, controller_args=(), record=None,
                  params_file=None, native=True):
    """
    Fly the schedule above with our controller, then PX4's; return the figures.

    ``record`` names a bag directory: the recorder records the contract's topics
    from before the controller starts (``dtdo identify`` reads such a flight when
    ``controller_args`` turn ``sysid.amplitude`` on). ``params_file`` replaces
    ``config/airframes/px4_sih.yaml``, ``config/px4/offboard.yaml`` (its overrides
    for PX4: delay, ``state_timeout``, gains) and ``config/px4/sih.yaml`` (SIH's
    motor lag as flown, the poles for it) as the controller's parameters (an
    identified airframe, a tuned file). ``native`` false skips PX4's own flight.
    """
    files = (params_file,) if params_file else tuple(os.path.join(ROOT, f) for f in PX4_SIH_FILES)
    args = tuple(a for f in files for a in ('--params-file', f)) + tuple(controller_args)
    noise = sih_noise_scale()  # a patched SIH's noise scales, refused before flying if bad
    out = {'fault': f'{ROTOR_FAULT[0]} {ROTOR_FAULT[1]!r} at {SCHEDULE["fault"]:g} s',
           'controller_args': list(args),
           **({'sih_noise_scale': noise} if noise else {}),
           'dtdo': _flight(px4_dir, domain, boot, 'dtdo', args, record)}
    if native:
        out['px4'] = _flight(px4_dir, domain, boot, 'px4', (), None)
        for key, pick in (('px4_over_dtdo', lambda f: f.get('post_fault_rms')),
                          ('px4_over_dtdo_truth',
                           lambda f: f.get('truth', {}).get('post_fault_rms'))):
            a, b = pick(out['dtdo']), pick(out['px4'])
            if a and b:
                out[key] = [pb / pa if pa > 0 else None for pa, pb in zip(a, b)]
    return out


class _BridgePilot:
    """Our controller's side of a flight: the reference topic and the bridge's services."""

    def __init__(self, node):
        from std_srvs.srv import Trigger

        from . import messages as m

        self.node, self.answers, self._futures, self._request = node, {}, {}, Trigger.Request
        self._stamped = m.vector3_stamped
        self.pub = node.create_publisher(m.Vector3Stamped, 'attitude_reference', m.RELIABLE_QOS)
        self.clients = {n: node.create_client(Trigger, f'px4_bridge/{n}')
                        for n in ('offboard', 'arm')}

    def step(self, angles, yaw_rate=0.0):
        """Publish the reference; collect the services' answers."""
        self.pub.publish(self._stamped(self.node.get_clock().now().to_msg(), angles))
        for name, future in self._futures.items():
            if future.done() and name not in self.answers:
                self.answers[name] = future.result().message

    def command(self, name):
        """Call ``px4_bridge/<name>``."""
        self._futures[name] = self.clients[name].call_async(self._request())


def _start_dtdo(env, run_dir, controller_args, record):
    """Start the recorder (when recording), the bridge and the controller; return them."""
    from .entry import NODE_COMMAND
    from .ros_bench import popen

    def start(exe, args):
        return popen([*NODE_COMMAND, exe, '--ros-args', *args], env=env,
                     stdout=open(os.path.join(run_dir, f'{exe}.log'), 'w'),
                     stderr=subprocess.STDOUT)
    recorder = []
    if record is not None:
        from ..params.nodes import CONTRACT_TOPICS
        topics = ','.join((*CONTRACT_TOPICS, '/fmu/out/vehicle_odometry'))  # PX4's raw stamps
        recorder = [start('recorder', ('-p', f'output:={record}', '-p', f'topics:={topics}'))]
    return recorder, [start('px4_bridge', ('-p', 'altitude_hold:=true')),
                      start('controller', controller_args)]


def _flight(px4_dir, domain, boot, pilot, controller_args, record):
    """Fly one pilot (``dtdo`` through the bridge, or ``px4``'s own) on a fresh PX4."""
    import rclpy
    from px4_msgs.msg import OffboardControlMode, VehicleOdometry, VehicleStatus
    from rclpy.context import Context
    from rclpy.experimental import EventsExecutor

    from .px4_bridge import PX4_IN_QOS, PX4_OUT_QOS
    from .px4_native import NativePilot
    from .ros_bench import interrupt
    from ..core.euler import euler_nearest
    from ..core.px4 import ned_frd_to_enu_flu
    from ..sim.references import make_reference

    env = _env(domain)
    run_dir = os.path.join(ROOT, 'runs', 'px4_sitl', pilot)
    board = os.path.join(px4_dir, 'PX4-Autopilot', 'build', 'px4_sitl_sihlite')
    stack = _start_px4(px4_dir, run_dir, env)
    recorder, nodes = [], []
    if pilot == 'dtdo':
        recorder, nodes = _start_dtdo(env, run_dir, controller_args, record)
    time.sleep(boot)
    os.environ.update({k: env[k] for k in ('FASTDDS_BUILTIN_TRANSPORTS', 'RMW_IMPLEMENTATION')})
    ctx = Context()
    rclpy.init(args=[], context=ctx, domain_id=domain)  # not dtdo's own -p arguments
    node = rclpy.create_node('px4_bench', context=ctx)
    odom, beats = [], []
    node.create_subscription(VehicleOdometry, '/fmu/out/vehicle_odometry', lambda msg: odom.append(
        (time.monotonic(), tuple(msg.q), tuple(msg.position), int(msg.timestamp_sample))),
        PX4_OUT_QOS)
    node.create_subscription(OffboardControlMode, '/fmu/in/offboard_control_mode',
                             lambda msg: beats.append(time.monotonic()), PX4_IN_QOS)
    modes = []  # (time, nav_state, arming_state, failsafe): does PX4 leave offboard?
    node.create_subscription(VehicleStatus, '/fmu/out/vehicle_status_v2', lambda msg: modes.append(
        (time.monotonic(), int(msg.nav_state), int(msg.arming_state), bool(msg.failsafe))),
        PX4_OUT_QOS)
    flier = _BridgePilot(node) if pilot == 'dtdo' else NativePilot(node)
    wave = make_reference('wave', (0.2, 0.2, 0.5), 0.3, 0.5, 0.0, (0.5, 0.35))
    executor = EventsExecutor(context=ctx)
    executor.add_node(node)
    refs, sent, state = [], set(), {'yaw0': None, 'done': False, 'fault': None}

    def tick():  # 100 Hz: the reference, the schedule's calls and fault, their answers
        now = time.monotonic()
        if odom and state['yaw0'] is None:
            state['yaw0'] = euler_nearest(ned_frd_to_enu_flu(odom[-1][1]))[2]
        if state['yaw0'] is None:
            return
        t = now - beats[0] if beats else -1.0
        angles, rates = ((0.0, 0.0, 0.0), (0.0, 0.0, 0.0)) if t < SCHEDULE['wave'] else \
            wave.sample(t - SCHEDULE['wave'])
        angles = (angles[0], angles[1], angles[2] + state['yaw0'])
        flier.step(angles, rates[2])
        refs.append((now, *angles))
        for name in ('offboard', 'arm'):
            if t >= SCHEDULE[name] and name not in sent:
                sent.add(name)
                flier.command(name)
        if t >= SCHEDULE['fault'] and state['fault'] is None:
            state['fault'] = _set_fault(board, os.path.join(run_dir, 'rootfs'))
        state['done'] = t >= SCHEDULE['end']
    # A timer, not a polling loop: the probe took 40% of a core polling every 2 ms.
    node.create_timer(0.01, tick)
    deadline = time.monotonic() + 60.0
    try:
        while time.monotonic() < deadline and not state['done']:
            executor.spin_once(timeout_sec=0.1)
    finally:  # our nodes first (PX4 then sees the heartbeat stop), then PX4, then the agent
        codes = [interrupt([p])[0] for p in nodes]
        stopped = time.monotonic()
        if nodes:  # PX4's failsafe: out of offboard within COM_OF_LOSS_T of the last beat
            wait = float(PX4_PARAMS['COM_OF_LOSS_T']) + 3.0
            while time.monotonic() - stopped < wait:
                executor.spin_once(timeout_sec=0.05)
        codes += [interrupt([p])[0] for p in stack[::-1]]
        codes += [interrupt(recorder, timeout=30.0)[0]] if recorder else []
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)
    out = _figures(odom, refs, beats, dict(flier.answers), codes[:len(nodes)],
                   _truth(os.path.join(run_dir, 'rootfs')))
    out['fault_set'] = None if state['fault'] is None else state['fault'].wait(10.0)
    if nodes:
        out['after_our_nodes_stopped'] = _left_offboard(modes, stopped, beats)
    if record is not None:
        out.update(bag=record, recorder_exit_code=codes[-1])
    return out


def _left_offboard(modes, stopped, beats):
    """
    Say what PX4 did once our nodes stopped: its mode before, and when it left offboard.

    ``modes`` holds (time, nav_state, arming_state, failsafe) of each
    ``vehicle_status``; leaving offboard is the first one after ``stopped`` in
    another mode or in failsafe (PX4 holds for ``COM_FAIL_ACT_T`` before its
    failsafe action).
    """
    offboard = 14  # VehicleStatus.NAVIGATION_STATE_OFFBOARD
    before = [m for m in modes if m[0] <= stopped]
    after = [m for m in modes if m[0] > stopped and (m[1] != offboard or m[3])]
    last_beat = max((b for b in beats if b <= stopped), default=None)
    return {'nav_state_before': before[-1][1] if before else None,
            'nav_state_after': after[0][1] if after else None,
            'failsafe_after': after[0][3] if after else None,
            'left_offboard_s_after_last_heartbeat': None if not after or last_beat is None
            else round(after[0][0] - last_beat, 3),
            'armed_after': after[-1][2] == 2 if after else None,
            'status_messages_after': sum(m[0] > stopped for m in modes)}


def _truth(rootfs):
    """Return the flight's PX4 log (SIH's ground truth), or the reason there is none."""
    from ..bags.ulog import newest_log, read_px4_log
    from ..core.exceptions import BagError

    path = newest_log(rootfs)
    if path is None:
        return f'no PX4 log under {rootfs}/log'
    try:
        return read_px4_log(path)
    except BagError as exc:
        return str(exc)


def _rms(e):
    import numpy as np

    return np.sqrt(np.mean(e ** 2, axis=0)).tolist() if len(e) else None


def _angles(quats, near=None):
    """
    Return continuous ZYX angles (FLU in ENU) of PX4 quaternions (w, x, y, z: FRD in NED).

    Each nearest the one before, or nearest ``near`` (an array of angles) where given.
    """
    import numpy as np

    from ..core.euler import euler_nearest
    from ..core.px4 import ned_frd_to_enu_flu as convert

    prev, out = (0.0, 0.0, 0.0), []
    for i, q in enumerate(quats):
        prev = euler_nearest(convert(q), prev if near is None else tuple(near[i]))
        out.append(prev)
    return np.array(out)


def _figures(odom, refs, beats, answers, codes, truth=None):
    """
    Return the bench's figures from what the probe recorded.

    ``odom`` holds (receive time, q, position, ``timestamp_sample``) per
    odometry message; ``truth`` the flight's PX4 log
    (:class:`~dtdo_attitude.bags.ulog.Px4Log`), or why there is none.
    """
    import numpy as np

    if not beats or len(odom) < 100:
        return {'flown': False, 'answers': answers, 'exit_codes': codes,
                'odometry': len(odom), 'heartbeats': len(beats)}
    t0 = beats[0]
    t_o = np.array([o[0] for o in odom]) - t0
    att = _angles([o[1] for o in odom])
    r = np.array(refs)
    ref = np.column_stack([np.interp(t_o, r[:, 0] - t0, r[:, 1 + j]) for j in range(3)])
    e = wrapped(att - ref)
    post = (t_o >= SCHEDULE['fault'] + 1.0) & (t_o <= SCHEDULE['end'])
    if not post.any():  # a schedule without a fault: the whole flight after the climb
        post = t_o >= SCHEDULE['arm'] + 5.0
    before = (t_o >= SCHEDULE['wave'] + 1.0) & (t_o < SCHEDULE['fault'])
    # The flight's gaps: after its end the probe stops spinning while our nodes are stopped.
    t_f = t_o[t_o <= SCHEDULE['end']]
    gaps = np.diff(t_f) * 1e3
    alt = -(np.array([o[2][2] for o in odom]) - odom[0][2][2])
    out = {'flown': True, 'answers': answers, 'exit_codes': codes,
           'post_fault_rms': _rms(e[post]),
           'post_fault_peak': np.max(np.abs(e[post]), axis=0).tolist(),
           'wave_rms_before_fault': _rms(e[before]),
           'altitude_max': float(np.max(alt)),
           'error_each_second': [[round(float(v), 4) for v in e[np.argmin(np.abs(t_o - k))]]
                                 + [round(float(alt[np.argmin(np.abs(t_o - k))]), 2)]
                                 for k in range(int(SCHEDULE['end']) + 1)],
           'odometry_hz': float(1e3 / np.mean(gaps)),
           'odometry_gap_ms': {'p50': float(np.percentile(gaps, 50)),
                               'p95': float(np.percentile(gaps, 95)),
                               'max': float(np.max(gaps)),
                               # when the longest gap ended (s from the first heartbeat)
                               'max_at_s': float(t_f[1 + int(np.argmax(gaps))]),
                               'over_50ms_after_arm': int(np.sum(
                                   (gaps > 50.0) & (t_f[1:] > SCHEDULE['arm'])))}}
    if truth is None or isinstance(truth, str):
        out['truth'] = {'available': False, 'reason': truth or 'no ground truth read'}
        return out
    out.update(_truth_figures(truth, odom, att, ref, post, before))
    return out


def _logged_error(log, t_us, near):
    """Return PX4's logged estimate off SIH's truth at PX4's instants ``t_us`` (NaN outside)."""
    import numpy as np

    q_true, q_est = log.truth.at(t_us), log.estimate.at(t_us)
    out = np.full((len(t_us), 3), np.nan)
    inside = np.all(np.isfinite(q_true), axis=1) & np.all(np.isfinite(q_est), axis=1)
    out[inside] = wrapped(_angles(q_est[inside], near=near[inside])
                          - _angles(q_true[inside], near=near[inside]))
    return out


def _truth_figures(log, odom, att, ref, post, before):
    """
    Return the truth's error against the reference and the estimate's against the truth.

    At each odometry sample's instant (its ``timestamp_sample`` taken back to PX4's
    clock): SIH's attitude there; windows ``post`` and ``before`` as the odometry's.
    ``clock_check_rad`` is how far PX4's logged estimate at those instants is from
    the odometry (median angle; the same estimate, so near zero when the clocks agree).
    ``post_fault_change_rms`` is the RMS of the estimate's error's change over
    :data:`LOOP_S` after the fault, from the log's estimate and truth: the part of
    the odometry's error that a pilot acting that long after its sample cannot
    answer, were the vehicle to follow its command at once.
    """
    import numpy as np

    t = log.px4_clock([o[3] for o in odom])
    q = log.truth.at(t)
    ok = np.all(np.isfinite(q), axis=1)
    post, before = post & ok, before & ok
    if not post.any():
        return {'truth': {'available': False, 'reason': f'{log.truth.topic} does not cover '
                          f'the flight after the fault ({int(ok.sum())} odometry samples '
                          f'inside)'}}
    true = np.full_like(att, np.nan)
    true[ok] = _angles(q[ok], near=att[ok])
    e = wrapped(true - ref)
    est = wrapped(att - true)   # PX4's estimate, what both pilots fly on, off the truth
    logged = log.estimate.at(t[ok])
    flown = np.array([o[1] for o in odom], dtype=float)[ok]
    cos = np.clip(np.abs(np.sum(logged * flown, axis=1)), 0.0, 1.0)
    now, later = (_logged_error(log, t[post] + lag, att[post]) for lag in (0.0, LOOP_S * 1e6))
    change = wrapped(later - now)
    change = change[np.all(np.isfinite(change), axis=1)]
    return {'truth': {'available': True, 'post_fault_rms': _rms(e[post]),
                      'post_fault_peak': np.max(np.abs(e[post]), axis=0).tolist(),
                      'wave_rms_before_fault': _rms(e[before]),
                      'samples': int(ok.sum()), 'log': log.path,
                      'clock_check_rad': float(np.nanmedian(2.0 * np.arccos(cos)))},
            'estimate_error': {'post_fault_rms': _rms(est[post]),
                               'post_fault_change_rms': _rms(change),
                               'post_fault_mean': np.mean(est[post], axis=0).tolist(),
                               'before_fault_rms': _rms(est[before]),
                               'before_fault_mean': np.mean(est[before], axis=0).tolist()
                               if before.any() else None}}


__all__ = ['run_px4_bench']
