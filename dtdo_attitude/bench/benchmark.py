"""
Head-to-head benchmark of the DTDO law against PID (PX4), INDI and LADRC.

Protocol (also written into BENCHMARKS.md):

1. Same conditions for every controller: 10 ms control period, the same
   per-axis command limit, the same sensor noise, the same plants. The
   anchors (:mod:`.anchors`: PX4's and the Crazyflie firmware's shipped gains,
   untuned) fly at their sources' loop rates, 800 and 500 Hz.
2. Same tuning budget, per vehicle: :data:`BUDGET` candidate gain sets per
   controller and vehicle (:func:`vehicles`), drawn by a seeded search over that
   controller's own box (:data:`SEARCH`). The objective is robust: the worst,
   over that vehicle's **training set** (:func:`training_set`), of the mean RMS
   tracking error over the axes. A candidate that diverges or reaches the
   command limit in any training scenario is rejected; DTDO candidates are
   screened by the linear analysis on the training conditions before any
   simulation.
3. The **test set** (:func:`test_set`) is never seen in tuning: faults, noise,
   delay and inertia beyond the training range, every airframe of
   ``config/airframes/`` and a per-rotor loss on the rigid-body plant; each
   case is flown with the gains tuned for its vehicle.
"""

import dataclasses
import functools
import json
import math
import os
import time
from dataclasses import dataclass

import numpy as np

from ..bench.baselines import make
from ..sim.batch import ADDITIVE, LOSS, Conditions, simulate_batch
from ..core import defaults as D
from ..core.model import QuadModel

COMMAND_LIMIT = 30.0                       # control units, every axis, on the paper's model
TUNING_NOISE = 1e-4                        # rad (and 10x that in rad/s), in every scenario
TUNING_DURATION = 15.0
DURATION = 30.0
FAULT_TIME = 10.0
LAG_AIRFRAME = 'px4_sih'                   # the airframe of the rotor-loss case
DRAWS = 5                                  # sensor-noise draws of each test figure's spread
AIRFRAME_TUNING_DURATION = 10.0            # s: an airframe's training runs
TUNING_STEP = 5e-3                         # s: their RK4 step (rotor lag exact; 1e-4 rel. of 1 ms)
AIRFRAME_STEP = 2.5e-3                     # s: the airframe test cases' RK4 step (1e-5 rel.)
BUDGET = (64, 32)                          # random draws, then local draws around the best
SATURATION_BUDGET = 0.02                   # fraction of periods a candidate may sit at the limit
CONTROLLERS = ('dtdo', 'dtdo_q', 'dtdo_none', 'pid', 'indi', 'ladrc')
SEARCH = {  # name: {gain: (low, high, 'lin' | 'log')}
    # DTDO: real, non-alternating closed-loop poles at -a1, -zeta in (0, 0.95].
    'dtdo': {'a1': (-0.95, 0.0, 'lin'), 'zeta': (-0.95, 0.0, 'lin')},
    'dtdo_q': {'a1': (-0.95, 0.0, 'lin'), 'zeta': (-0.95, 0.0, 'lin'),
               'observer_bandwidth': (1.0, 50.0, 'log')},
    'dtdo_none': {'a1': (-0.95, 0.0, 'lin'), 'zeta': (-0.95, 0.0, 'lin')},
    'pid': {'kp_att': (1.0, 30.0, 'log'), 'kp_rate': (5.0, 300.0, 'log'),
            'ki_rate': (1.0, 3000.0, 'log'), 'kd_rate': (0.01, 3.0, 'log'),
            'integrator_fraction': (0.05, 1.0, 'lin')},
    'indi': {'kp_att': (1.0, 40.0, 'log'), 'kp_rate': (5.0, 150.0, 'log'),
             'cutoff': (10.0, 140.0, 'log')},
    'ladrc': {'omega_c': (2.0, 60.0, 'log'), 'observer_ratio': (3.0, 10.0, 'lin')},
}
# Untuned: the ROS configuration (node defaults; an airframe file's gains on its airframe).
EXTRA = {'dtdo_default': ('dtdo', {'a1': D.NODE_A1[0], 'zeta': D.NODE_ZETA[0]})}
# Untuned: the gains shipped for one vehicle (bench/anchors.py), flown only on it.
ANCHORS = {'pid_px4': 'pid', 'pid_crazyflie': 'pid_crazyflie'}
FAULT_SCENARIOS = ('paper_fault', 'torque_step', 'loss_50_roll', 'rotor_loss_30',
                   'paper_fault_imu_100hz', 'px4_sih_imu_100hz', 'crazyflie_imu_250hz')
NOISE_SCENARIOS = ('noise_1mrad', 'noise_bmi088_100hz')
# Bosch BMI088 (Crazyflie 2.1, many Pixhawks), data sheet BST-BMI088-DS001: gyroscope rate
# noise density 0.014 deg/s/sqrt(Hz). At a sample rate r a rate sample's white noise is
# density * sqrt(r / 2); the attitude of an estimator that integrates the gyro (EKF2, the
# Crazyflie's) carries its angle random walk over one sample, density * sqrt(1 / r). Its slow
# errors (bias, the accelerometer's corrections) are not modelled.
BMI088 = {'gyro_density_dps': 0.014}
# PX4's vehicle_odometry over uXRCE-DDS as measured on SITL (issue #27: 99.3 Hz, gaps p95
# 12.4 ms, stamps 10 ms apart with 3.5 ms sd): 100 Hz, uniform jitter 9 ms, 0.7% lost,
# 4 ms to the controller; the phase is not the tick's.
PX4_ODOMETRY = dict(rate=100.0, latency=0.004, jitter=0.009, drop=0.007)
CRAZYFLIE_IMU = dict(rate=250.0, latency=0.002, jitter=0.002, drop=0.01)


def bmi088_noise(rate):
    """Return (attitude, rate) noise std (rad, rad/s) of one BMI088 sample at ``rate`` Hz."""
    density = math.radians(BMI088['gyro_density_dps'])
    return density * math.sqrt(1.0 / rate), density * math.sqrt(rate / 2.0)


def imu_stream(timing, seed=7, start=0.0037):
    """Return a case's Imu stream: the timing, its seed and its first sample's phase (s)."""
    from ..sim.sensor import TimingSpec

    return TimingSpec(**timing), seed, start


def controller_kind(name):
    """Return the batch controller that ``name`` (a protocol, extra or anchor name) runs."""
    if name.endswith(TICK):
        return controller_kind(name[:-len(TICK)])
    if name in ANCHORS:
        return ANCHORS[name]
    return EXTRA[name][0] if name in EXTRA else 'dtdo' if name == 'dtdo_q' else name


STREAM = '_stream'  # a tuning target's suffix: the vehicle measured through its Imu stream
TICK = '_tick'      # a baseline on a stream target flying its vehicle's tick-tuned gains


def vehicles():
    """
    Return the tuning targets: each vehicle, then the streamed ones again.

    The paper's model, then each other airframe file, then each vehicle measured
    through its stack's Imu stream (``NAME_stream``) where a test case flies that stream.
    """
    names = ['paper', *[a for a in airframe_names() if a != 'paper']]
    streamed = {c.vehicle for c in test_set() if c.imu is not None}
    return names + [n + STREAM for n in names if n + STREAM in streamed]


def base_vehicle(target):
    """Return the vehicle of a tuning target (``px4_sih_stream`` -> ``px4_sih``)."""
    return target[:-len(STREAM)] if target.endswith(STREAM) else target


@dataclass(frozen=True)
class Case:
    """
    One benchmark scenario: a batch of one run on one plant.

    ``airframe`` None flies the paper's model on the continuous plant (RK4,
    1 ms) with the paper's erf reference and d1/d2 disturbances; otherwise
    the named airframe (rigid body where the file says so) with its
    scenario's wave reference and command limit.
    """

    name: str
    description: str
    cond: Conditions
    airframe: str = None
    motor_scale: float = 1.0
    duration: float = DURATION
    step: float = 1e-3
    imu: tuple = None

    @property
    def vehicle(self):
        """
        Name the tuning target whose gains fly this case.

        The vehicle (``paper`` for the paper's model), with :data:`STREAM` when the case
        measures through an Imu stream.
        """
        return (self.airframe or 'paper') + (STREAM if self.imu is not None else '')


def _paper(name, description, duration=DURATION, imu=None, **kw):
    kw.setdefault('noise_angle', TUNING_NOISE)
    kw.setdefault('noise_rate', 10 * TUNING_NOISE)
    return Case(name, description, Conditions.nominal(1, fault_onset=kw.pop('fault_onset',
                                                                            FAULT_TIME), **kw),
                duration=duration, imu=imu)


def training_set(vehicle='paper'):
    """
    Return the :class:`Case` list tuning sees for ``vehicle`` (no fault; whole-run RMS).

    The paper's model: nominal, 0.3 T0 of input delay, inertia 20% low. An
    airframe: the same on its rigid body with its scenario's waves, and its
    motors 2x slower than its model where they lag. A stream target
    (``NAME_stream``): the same scenarios measured through the Imu stream the
    vehicle's stack delivers (:func:`training_stream`), with the BMI088's noise at
    its rate, in another realization than the test cases'.
    """
    if vehicle.endswith(STREAM):
        return [_through_stream(c, base_vehicle(vehicle)) for c in
                training_set(base_vehicle(vehicle))]
    none = math.inf
    if vehicle == 'paper':
        return [
            _paper('nominal', 'nominal, 0.1 mrad / 1 mrad/s noise', TUNING_DURATION,
                   fault_onset=none),
            _paper('delay_30pct', 'input delay 0.3 T0', TUNING_DURATION, fault_onset=none,
                   delay=0.3),
            _paper('inertia_-20pct', 'true inertia 20% below the model', TUNING_DURATION,
                   fault_onset=none, inertia_scale=0.8),
        ]
    kw = dict(fault=False, training=True)
    out = [_airframe(f'{vehicle}_nominal', f'{vehicle} rigid body, waves, 0.1 mrad noise',
                     vehicle, **kw),
           _airframe(f'{vehicle}_delay_30pct', f'{vehicle}: input delay 0.3 T0', vehicle,
                     delay=0.3, **kw),
           _airframe(f'{vehicle}_inertia_-20pct', f'{vehicle}: true inertia 20% below the '
                     'model', vehicle, inertia_scale=0.8, **kw)]
    if _scenario(vehicle).model.motor_time_constant > 0.0:
        out.append(_airframe(f'{vehicle}_motors_2x', f'{vehicle}: motors 2x slower than the '
                             'model', vehicle, motor_scale=2.0, **kw))
    return out


TRAINING_STREAM_SEED = 11       # the training streams' realization (the test cases': 7)
TRAINING_STREAM_PHASE = 0.0061   # s: their first sample (the test cases': 3.7 ms)


def training_stream(vehicle):
    """
    Return ``(timing, label)``: the Imu stream a vehicle's stack delivers.

    The crazyflie's own 250 Hz Imu; PX4's 100 Hz odometry over uXRCE-DDS on every
    other vehicle, the paper's model included (the test set's sensor cases).
    """
    if vehicle == 'crazyflie':
        return CRAZYFLIE_IMU, 'a 250 Hz Imu (asynchronous, 2 ms jitter, 1% lost)'
    return PX4_ODOMETRY, "PX4's odometry stream (100 Hz, asynchronous, 9 ms jitter, 0.7% lost)"


def _through_stream(case, vehicle):
    """Return a training case measured through ``vehicle``'s stream with BMI088 noise."""
    timing, label = training_stream(vehicle)
    cond = dataclasses.replace(case.cond)
    cond.noise_angle, cond.noise_rate = (np.full_like(case.cond.noise_angle, v)
                                         for v in bmi088_noise(timing['rate']))
    return dataclasses.replace(
        case, name=f'{case.name}_stream_{timing["rate"]:g}hz',
        description=f'{case.description}, through {label}, BMI088 noise', cond=cond,
        imu=imu_stream(timing, seed=TRAINING_STREAM_SEED, start=TRAINING_STREAM_PHASE))


def _airframe(name, description, airframe, fault=True, rotor_loss=None, motor_scale=1.0,
              training=False, imu=None, **conditions):
    scen = _scenario(airframe, motor_scale)
    kw = dict(fault_onset=scen.fault.onset_time if fault or rotor_loss else math.inf,
              disturbance_amplitude=0.0, noise_angle=TUNING_NOISE, noise_rate=10 * TUNING_NOISE,
              **conditions)
    if fault:
        kw.update(fault_type=ADDITIVE, fault_magnitude=[scen.fault.magnitude],
                  fault_time_constant=scen.fault.time_constant)
    if rotor_loss is not None:
        kw['rotor_loss'] = [rotor_loss]
    if training:
        return Case(name, description, Conditions.nominal(1, **kw), airframe, motor_scale,
                    AIRFRAME_TUNING_DURATION, TUNING_STEP)
    return Case(name, description, Conditions.nominal(1, **kw), airframe, motor_scale,
                scen.duration, AIRFRAME_STEP, imu)


def test_set():
    """Return the held-out :class:`Case` list (figures from the event on)."""
    roll = [[True, False, False]]
    out = [
        _paper('paper_fault', "the paper's additive fault mu -> (5, 5, 5), tau 1 s",
               fault_type=ADDITIVE, fault_magnitude=[[5.0, 5.0, 5.0]]),
        _paper('torque_step', 'step torque of 30% of authority (9 units) on every axis',
               step_torque=[[0.3 * COMMAND_LIMIT] * 3]),
        _paper('loss_50_roll', '50% loss of effectiveness on roll',
               fault_type=LOSS, fault_magnitude=[[0.5, 0.0, 0.0]], fault_axes=roll),
        _paper('noise_1mrad', 'paper disturbances + 1 mrad / 10 mrad/s noise',
               noise_angle=1e-3, noise_rate=1e-2),
        _paper('delay_50pct', 'input delay 0.5 T0 (5 ms)', delay=0.5),
        _paper('inertia_+30pct', 'true inertia 30% above the model', inertia_scale=1.3),
    ]
    for name in airframe_names():
        out.append(_airframe(f'airframe_{name}', f'{name}: additive moment fault of 10% of '
                             'the authority from 5 s, wave reference', name))
    out.append(_airframe('rotor_loss_30', f'{LAG_AIRFRAME} rigid body: rotor 1 loses 30% of '
                         'its thrust at 5 s', LAG_AIRFRAME, fault=False,
                         rotor_loss=[0.3, 0.0, 0.0, 0.0]))
    return out + _sensor_cases()


def _sensor_cases():
    """Return the cases measured through real Imu streams with BMI088 noise."""
    px4, cf = imu_stream(PX4_ODOMETRY), imu_stream(CRAZYFLIE_IMU)
    a100, r100 = bmi088_noise(PX4_ODOMETRY['rate'])
    a250, r250 = bmi088_noise(CRAZYFLIE_IMU['rate'])
    odometry = "PX4's odometry stream (100 Hz, asynchronous, 9 ms jitter, 0.7% lost)"
    out = [
        _paper('paper_fault_imu_100hz', f"the paper's fault through {odometry}, BMI088 noise",
               imu=px4, fault_type=ADDITIVE, fault_magnitude=[[5.0, 5.0, 5.0]],
               noise_angle=a100, noise_rate=r100),
        _paper('noise_bmi088_100hz', f'paper disturbances through {odometry}, BMI088 noise',
               imu=px4, noise_angle=a100, noise_rate=r100)]
    px = _airframe('px4_sih_imu_100hz', f'px4_sih: the 10% moment fault through {odometry}, '
                   'BMI088 noise', 'px4_sih', imu=px4)
    crazy = _airframe('crazyflie_imu_250hz', 'crazyflie: the 10% moment fault through a 250 Hz '
                      'Imu (asynchronous, 2 ms jitter, 1% lost), BMI088 noise', 'crazyflie',
                      imu=cf)
    for case, (a, r) in ((px, (a100, r100)), (crazy, (a250, r250))):
        case.cond.noise_angle[:] = a
        case.cond.noise_rate[:] = r
    return out + [px, crazy]


def airframe_names():
    """Return the names of the airframes shipped in ``config/airframes``."""
    from ..params.scenario import config_dir

    folder = os.path.join(config_dir(), 'airframes')
    return sorted(f[:-5] for f in os.listdir(folder) if f.endswith('.yaml'))


@functools.lru_cache(maxsize=32)
def _scenario(airframe, motor_scale=1.0):
    from ..params.scenario import load

    return load('airframe', {'rotor.time_constant_scale': motor_scale}, airframe=airframe)


@functools.lru_cache(maxsize=8)
def shipped_gains(airframe):
    """
    Return the gains the node flies with ``airframe``'s file: its ``gains: auto`` design.

    The design for the file's physics over the node's defaults
    (:func:`~dtdo_attitude.bench.timing.scenario`: its 3 ms ``model.input_delay``,
    where the scenario file has the paper's 0), as ``ros2 run dtdo_attitude controller
    --ros-args --params-file config/airframes/NAME.yaml`` designs it.
    """
    from .timing import scenario

    return scenario(airframe).gains


@functools.lru_cache(maxsize=1)
def paper_node_design():
    """Return (model, Design) of a node started with no parameters, at the paper's limit."""
    from ..params.nodes import controller_defaults
    from ..params.scenario import design_of, model_of

    values = {**controller_defaults(), 'command_limit': (COMMAND_LIMIT,) * 3}
    return model_of(values), design_of(values)


def _paper_design():
    """Return what a node started with no parameters flies on the paper's model (gains: auto)."""
    g = paper_node_design()[1].gains
    return {'a1': g.a1[0], 'zeta': g.zeta[0], 'observer_bandwidth': g.observer_bandwidth}


def _setting(case):
    """Return (model, airframe, reference, command limit, dtdo options) of a case."""
    if case.airframe is None:  # the node's gains: auto design on the paper's model
        return QuadModel(), None, None, COMMAND_LIMIT, {'default': _paper_design()}
    from ..sim.build import reference

    s = _scenario(case.airframe, case.motor_scale)
    g = shipped_gains(case.airframe)
    options = {'lag_compensation': g.lag_compensation,
               'default': {'a1': g.a1[0], 'zeta': g.zeta[0],
                           'observer_bandwidth': g.observer_bandwidth}}
    return (s.model, s.airframe, reference(s.reference), np.asarray(s.gains.command_limit),
            options)


def _gains_for(name, gains, options):
    if not controller_kind(name).startswith('dtdo'):
        return dict(gains)
    out = dict(gains)
    if name in EXTRA and 'default' in options:
        out.update(options['default'])
    if 'lag_compensation' in options:
        out['lag_compensation'] = options['lag_compensation']
    return out


def _flown_model(name, model):
    """Return ``model`` at the loop period controller ``name`` flies (an anchor's source's)."""
    if name not in ANCHORS:
        return model
    from .anchors import period

    return dataclasses.replace(model, sample_period=period(name))


def evaluate(name, gains, case, seed=0, history=False, n=None):
    """
    Simulate controller ``name`` with per-run ``gains`` (arrays) on ``case``.

    ``case`` is a :class:`Case` (repeated ``n`` times, one run per candidate)
    or, for the Monte Carlo, plain :class:`Conditions` on the paper's model.
    An anchor flies at its source's loop period.
    """
    if isinstance(case, Conditions):
        case = Case('draws', '', case)
    cond = case.cond if n is None else Conditions.concat([case.cond] * n)
    model, airframe, ref, limit, options = _setting(case)
    model = _flown_model(name, model)
    ctrl = make(controller_kind(name), model, _gains_for(name, gains, options), limit)
    # An anchor flies on its own gyro at its loop rate: PX4's rate loop never sees the odometry.
    return simulate_batch(ctrl, model, cond, case.duration, reference=ref,
                          command_limit=limit, seed=seed, history=history, airframe=airframe,
                          integration_step=case.step, imu=None if name in ANCHORS else case.imu)


def draw_candidates(space, n, rng, center=None, spread=0.3):
    """Draw ``n`` gain sets in ``space``: uniform (log or lin), or around ``center``."""
    out = {}
    for name, (lo, hi, kind) in space.items():
        if center is None:
            u = rng.random(n)
            v = lo * (hi / lo) ** u if kind == 'log' else lo + (hi - lo) * u
        elif kind == 'log':
            v = center[name] * np.exp(spread * rng.standard_normal(n))
        else:
            v = center[name] + spread * (hi - lo) * 0.2 * rng.standard_normal(n)
        out[name] = np.clip(v, lo, hi)
    return out


def feasible(name, gains, cases=None):
    """Screen DTDO candidates with the linear analysis on the training conditions."""
    n = len(next(iter(gains.values())))
    if not controller_kind(name).startswith('dtdo'):
        return np.ones(n, dtype=bool)
    from ..core.controller import DtdoGains
    from ..analysis.stability import analyze

    checks = [] if cases else [(QuadModel(), 1.0, 0.0, None, 1.0)]
    for case in cases or ():
        if case.airframe is None:
            checks.append((QuadModel(), float(case.cond.inertia_scale[0]),
                           float(case.cond.delay[0]), None, 1.0))
        else:
            s = _scenario(case.airframe)
            checks.append((s.model, float(case.cond.inertia_scale[0]),
                           float(case.cond.delay[0]),
                           s.model.motor_time_constant * case.motor_scale,
                           s.gains.lag_compensation))
    ok = np.zeros(n, dtype=bool)
    for i in range(n):
        ok[i] = True
        for model, scale, delay, tau, kappa in checks:
            g = DtdoGains(a1=(gains['a1'][i],) * 3, zeta=(gains['zeta'][i],) * 3,
                          use_observer=name != 'dtdo_none', discretization='zoh',
                          lag_compensation=kappa,
                          observer_bandwidth=float(gains.get('observer_bandwidth',
                                                             [0.0] * n)[i]))
            if not analyze(model, g, 'zoh', delay, scale, tau).spectral_radius < 1.0:
                ok[i] = False
                break
    return ok


def _grouped(name, gains, cases, seed, n):
    """
    Yield ``(case, figures)`` for every case, simulating cases that share a plant together.

    Cases on the same plant, duration and reference run in one batch of
    ``n`` runs each (one per candidate); ``figures`` holds that case's rows.
    """
    groups = {}
    for case in cases:
        groups.setdefault((case.airframe, case.motor_scale, case.duration, case.step,
                           case.imu), []).append(case)
    for members in groups.values():
        first = members[0]
        k = n * first.cond.n  # runs per case: n candidates (or draws) x the case's runs
        cond = Conditions.concat([c.cond for c in members for _ in range(n)])
        per_run = {key: np.concatenate([np.asarray(v, dtype=float)] * (len(members) * k // n))
                   for key, v in gains.items()}  # (n,) or per axis (n, 3)
        res = evaluate(name, per_run, dataclasses.replace(first, cond=cond), seed=seed)
        for i, case in enumerate(members):
            rows = slice(i * k, (i + 1) * k)
            yield case, {k: getattr(res, k)[rows] for k in (
                'rms_pre', 'rms_post', 'peak_post', 'recovery_time', 'peak_command',
                'diverged', 'saturated_fraction')}


def score_candidates(name, gains, cases, seed=1, allow_saturation=False):
    """
    Return the robust objective per candidate: the worst mean-axis RMS over ``cases``.

    Infinite for a candidate that diverges in any case, or that saturates there:
    sits at the command limit for more than :data:`SATURATION_BUDGET` of the
    periods (a reference start may touch the limit; flying on it is rejected),
    unless ``allow_saturation``.
    """
    return _scored(name, gains, cases, seed, allow_saturation)[0]


def _scored(name, gains, cases, seed, allow_saturation=False):
    """Return :func:`score_candidates`' objective and ``[(case, figures)]`` of the candidates."""
    n = len(next(iter(gains.values())))
    score, figures = np.zeros(n), []
    for case, res in _grouped(name, gains, cases, seed, n):
        bad = res['diverged'] | (~allow_saturation
                                 & (res['saturated_fraction'] > SATURATION_BUDGET))
        score = np.maximum(score, np.where(bad, math.inf, res['rms_pre'].mean(axis=1)))
        figures.append((case, res))
    return score, figures


def _row(case, res, i, post):
    """Return the table row of run ``i`` of ``res`` (figures of one case)."""
    limit = np.asarray(_setting(case)[3])
    rms = np.max(res['rms_post'] if post else res['rms_pre'], axis=1)
    return {'rms': float(rms[i]),
            'peak': float(np.max(res['peak_post'][i])) if post else None,
            'recovery': float(res['recovery_time'][i]) if post else None,
            'peak_command': float(np.max(res['peak_command'][i] / limit)),
            'diverged': bool(res['diverged'][i]),
            'saturated_fraction': float(res['saturated_fraction'][i])}


CONSTANT_FAULT = (0.2, -0.2, 0.2)   # fraction of the authority on each axis (6 units: paper)
FAULT_HOLD = (0.1, -0.1, 0.05)      # rad: the attitude held against it


def _vehicle_case(vehicle, cond=None):
    """Return a case on ``vehicle``'s plant (the paper's model, or an airframe's rigid body)."""
    vehicle = base_vehicle(vehicle)  # the rule is checked on the tick, for every target
    paper = vehicle == 'paper'
    return Case('constant_fault', '', cond, None if paper else vehicle,
                step=1e-3 if paper else TUNING_STEP)


def constant_fault_run(name, gains, within=3.0, vehicle='paper'):
    """
    Simulate the constant-fault check of :func:`rejects_constant_fault`; return the result.

    ``vehicle`` (the paper's model, or an airframe's rigid body) holds
    :data:`FAULT_HOLD`; :data:`CONSTANT_FAULT` of its command limit steps in at
    1 s, with no disturbance or noise; the run lasts ``within`` + 2 s, with history.
    """
    from ..sim.references import HoldReference

    n = len(next(iter(gains.values())))
    case = _vehicle_case(vehicle, Conditions.nominal(n))
    model, airframe, _, limit, options = _setting(case)
    model = _flown_model(name, model)
    fault = np.asarray(CONSTANT_FAULT) * limit
    cond = Conditions.nominal(n, fault_onset=1.0, fault_type=ADDITIVE,
                              fault_magnitude=[fault] * n, fault_time_constant=0.0,
                              disturbance_amplitude=0.0)
    ctrl = make(controller_kind(name), model, _gains_for(name, gains, options), limit)
    return simulate_batch(ctrl, model, cond, 1.0 + within + 1.0,
                          reference=HoldReference(FAULT_HOLD), command_limit=limit,
                          history=True, airframe=airframe, integration_step=case.step)


def rejects_constant_fault(name, gains, within=3.0, bound=1e-4, vehicle='paper'):
    """
    Tell per candidate whether it rejects a constant additive fault within its authority.

    A candidate of :func:`constant_fault_run` passes when it stays bounded and,
    from ``within`` seconds after the step on, holds every axis off the command
    limit with its error below ``bound`` (rad): the benchmark's admissibility
    rule, a controller that cannot hold attitude against a constant moment
    within its authority is not flown. The start (a 0.1 rad step from rest) and
    the fault's step may touch the limit.
    """
    res = constant_fault_run(name, gains, within, vehicle)
    limit = np.asarray(_setting(_vehicle_case(vehicle))[3])
    t, e = res.history['t'], np.abs(res.history['error'])
    late = t >= 1.0 + within
    err = e[late].max(axis=(0, 2))
    held = np.all(np.abs(res.history['command'][late]) < limit * (1 - 1e-9), axis=(0, 2))
    return ~res.diverged & held & (err < bound)


def tune(name, seed=1, budget=BUDGET, cases=None, vehicle='paper'):
    """
    Return ``(best gains, objective, evaluations, admissible, training rows)`` for ``name``.

    The objective is :func:`score_candidates` on the vehicle's training set (or
    ``cases``); a candidate
    must also pass :func:`rejects_constant_fault` (except ``dtdo_none``, which
    has no integral action by design: it is the observer's ablation). When no
    candidate is admissible (every one diverged or saturated somewhere), the
    best bounded one is returned with ``admissible`` False, so that the tables
    show what the controller does instead of a box centre. The training rows
    (``{case: row}``) are the chosen candidate's, from its tuning batch.
    """
    cases = training_set(vehicle) if cases is None else cases
    rng = np.random.default_rng(seed)
    best, best_score, evals = None, math.inf, 0
    fallback, fallback_score = None, math.inf
    best_rows = fallback_rows = None
    for stage, n in enumerate(budget):
        center = best if best is not None else fallback
        gains = draw_candidates(SEARCH[name], n, rng, None if stage == 0 else center)
        ok = feasible(name, gains, cases)
        score, loose = np.full(n, math.inf), np.full(n, math.inf)
        index = np.flatnonzero(ok)  # candidate -> its run in the simulated batch
        figures = None
        if ok.any():
            sub = {k: v[ok] for k, v in gains.items()}
            holds = (np.ones(int(ok.sum()), dtype=bool) if name == 'dtdo_none'
                     else rejects_constant_fault(name, sub, vehicle=vehicle))
            strict, figures = _scored(name, sub, cases, seed)
            score[ok] = np.where(holds, strict, math.inf)
            if not np.isfinite(score).any():  # the same runs, the limit rules waived
                waived = np.max([np.where(r['diverged'], math.inf, r['rms_pre'].mean(axis=1))
                                 for _, r in figures], axis=0)
                loose[ok] = np.where(holds | ~holds.any(), waived, math.inf)
        evals += n
        i = int(np.argmin(score))
        if score[i] < best_score:
            best_score, best = float(score[i]), {k: float(v[i]) for k, v in gains.items()}
            r = int(np.searchsorted(index, i))
            best_rows = {c.name: _row(c, f, r, False) for c, f in figures}
        j = int(np.argmin(loose))
        if loose[j] < fallback_score:
            fallback_score = float(loose[j])
            fallback = {k: float(v[j]) for k, v in gains.items()}
            r = int(np.searchsorted(index, j))
            fallback_rows = {c.name: _row(c, f, r, False) for c, f in figures}
    if best is None:
        return fallback, fallback_score, evals, False, fallback_rows
    return best, best_score, evals, True, best_rows


@dataclass
class Row:
    """Figures of one controller on one scenario (post-event window, rad, s, control units)."""

    rms: float
    peak: float
    recovery: float
    peak_command: float
    diverged: bool


def _draws(case, draws):
    """Return ``case`` flown ``draws`` times, each under its own sensor noise (run ids 0..)."""
    cond = Conditions.concat([case.cond] * draws)
    cond.run_id[:] = np.arange(draws)
    return dataclasses.replace(case, cond=cond)


def _rows(name, gains, cases, seed, post=True, draws=1):
    """
    Return ``{case: row}``: the figures of one gain set on each case.

    With ``draws`` > 1 each case flies once per sensor-noise draw in one batch;
    the row holds draw 0's figures and ``rms_seeds``, the RMS of every draw.
    """
    out = {}
    one = {k: np.array([v]) for k, v in gains.items()}
    for case, res in _grouped(name, one, [_draws(c, draws) for c in cases], seed, 1):
        out[case.name] = _row(case, res, 0, post)
        if draws > 1:
            rms = np.max(res['rms_post'] if post else res['rms_pre'], axis=1)
            out[case.name]['rms_seeds'] = [float(v) for v in rms]
    return out


def _anchor_gains(name, vehicle):
    """Return the shipped gains of anchor ``name``, converted for ``vehicle``."""
    from . import anchors

    s = _scenario(base_vehicle(vehicle))
    if name == 'pid_px4':
        return anchors.px4_defaults(s.model)
    return anchors.crazyflie_defaults(s.model, s.airframe)


def anchors_of(vehicle):
    """Return the anchors shipped for ``vehicle`` (bench/anchors.py)."""
    from .anchors import VEHICLES

    return [a for a, v in VEHICLES.items() if v == base_vehicle(vehicle)]


def _untuned(name, gains, train, seed, vehicle):
    """Return the tuning record and the training rows of a gain set flown as shipped."""
    one = {k: np.array([v]) for k, v in gains.items()}
    strict, figures = _scored(name, one, train, seed)
    waived = max(math.inf if r['diverged'][0] else float(r['rms_pre'][0].mean())
                 for _, r in figures)
    admissible = bool(np.isfinite(strict[0])) and bool(
        rejects_constant_fault(name, one, vehicle=vehicle)[0])
    rows = {c.name: _row(c, f, 0, False) for c, f in figures}
    return {'gains': dict(gains), 'evaluations': 0, 'admissible': admissible,
            'objective': float(strict[0]) if admissible else waived}, rows


def flown(vehicle):
    """Return the controllers flown on ``vehicle``: the tuned, the shipped, its anchors."""
    return [*CONTROLLERS, *EXTRA, *anchors_of(vehicle)]


def fly_controller(vehicle, name, seed=1, budget=BUDGET, draws=DRAWS):
    """
    Tune ``name`` for ``vehicle`` (or fly it as shipped); fly its training and test cases.

    Returns ``(record, training, rows)``: its gains and tuning record, its rows on
    the vehicle's training set, and its rows on the vehicle's test cases (the
    figures of sensor-noise draw 0 of ``seed``, and ``rms_seeds``: the RMS under
    each of ``draws`` noise draws). Each controller draws from its own generator
    seeded with ``seed``: the figures do not depend on which process, or in which
    order, the controllers are flown.
    """
    train = training_set(vehicle)
    if name in CONTROLLERS:
        gains, score, evals, admissible, rows = tune(name, seed, budget, train, vehicle)
        if gains is None:  # not one bounded candidate: the box centre, flagged
            gains = {k: float(math.sqrt(lo * hi) if kind == 'log' else 0.5 * (lo + hi))
                     for k, (lo, hi, kind) in SEARCH[name].items()}
            rows = _rows(name, gains, train, seed, post=False)
        record = {'gains': gains, 'objective': score, 'evaluations': evals,
                  'admissible': admissible}
    else:
        gains = EXTRA[name][1] if name in EXTRA else _anchor_gains(name, vehicle)
        record, rows = _untuned(name, gains, train, seed, vehicle)
    test = [c for c in test_set() if c.vehicle == vehicle]
    return record, rows, _rows(name, record['gains'], test, seed, draws=draws)


def fly_tick_tuned(target, baseline, gains, seed=1, draws=DRAWS):
    """
    Fly ``baseline`` with its vehicle's tick-tuned ``gains`` on a stream target's cases.

    Returns ``(record, training, rows)`` as :func:`fly_controller` does, for the name
    ``BASELINE_tick``: on a stream case the best baseline is the best of its two
    tunings (the one through the stream trades fault rejection for noise), so that no
    ratio rests on the weaker.
    """
    train = training_set(target)
    test = [c for c in test_set() if c.vehicle == target]
    name = baseline + TICK
    record, rows = _untuned(name, gains, train, seed, target)
    record['tuned_for'] = base_vehicle(target)
    return record, rows, _rows(name, gains, test, seed, draws=draws)


def _timed(fn, *args):
    t0 = time.perf_counter()
    out = fn(*args)
    return out, time.perf_counter() - t0


def _cost(job):
    """Guess a job's share of the work, to start the longest first (``seconds`` on record)."""
    vehicle, name = job
    rate = 8.0 if name in ANCHORS else 1.0       # the anchors fly at 500-800 Hz
    stream = 2.0 if vehicle.endswith(STREAM) else 1.0
    tuned = 3.0 if name in CONTROLLERS else 1.0  # two batches and the constant-fault check
    return rate * stream * tuned


def _schedule(seed, budget, draws, workers):
    """
    Fly every (vehicle, controller) job, longest first, on ``workers`` processes.

    Returns ``({(vehicle, name): (record, training, rows)}, {job: seconds})``. A
    stream vehicle's tick-tuned baselines are queued as soon as their gains are
    tuned on the base vehicle.
    """
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait

    names = vehicles()
    jobs = sorted(((v, n) for v in names for n in flown(v)), key=_cost, reverse=True)
    streams = [v for v in names if v.endswith(STREAM)]
    done, seconds = {}, {}

    def ticks_of(key):  # the tick jobs a finished job makes ready
        vehicle, name = key
        if name not in BASELINES:
            return []
        gains = done[key][0]['gains']
        return [((t, name + TICK), (fly_tick_tuned, t, name, gains, seed, draws))
                for t in streams if base_vehicle(t) == vehicle]

    work = [((v, n), (fly_controller, v, n, seed, budget, draws)) for v, n in jobs]
    if workers <= 1:
        while work:
            key, call = work.pop(0)
            done[key], seconds[key] = _timed(*call)
            work += ticks_of(key)
        return done, seconds
    with ProcessPoolExecutor(workers) as pool:
        pending = {pool.submit(_timed, *call): key for key, call in work}
        while pending:
            finished, _ = wait(pending, return_when=FIRST_COMPLETED)
            for future in finished:
                key = pending.pop(future)
                done[key], seconds[key] = future.result()
                for tick, call in ticks_of(key):
                    pending[pool.submit(_timed, *call)] = tick
    return done, seconds


def run(seed=1, budget=BUDGET, draws=DRAWS, workers=2):
    """Tune every controller per vehicle, then run each vehicle's training and test cases."""
    t0 = time.perf_counter()
    done, seconds = _schedule(seed, budget, draws, workers)
    names = vehicles()
    tuned = {v: {} for v in names}
    training = {v: {} for v in names}
    table = {}
    for v in names:  # in the order of the tables: tuned, shipped, anchors, tick-tuned
        ticks = [b + TICK for b in BASELINES if (v, b + TICK) in done]
        for n in [*flown(v), *ticks]:
            record, rows, test_rows = done[(v, n)]
            tuned[v][n], training[v][n] = record, rows
            table.setdefault(n, {}).update(test_rows)
    test = test_set()
    jobs = sorted(seconds.items(), key=lambda kv: -kv[1])
    return {'protocol': {'command_limit': COMMAND_LIMIT, 'tuning_noise': TUNING_NOISE,
                         'tuning_duration': TUNING_DURATION, 'duration': DURATION,
                         'fault_time': FAULT_TIME, 'budget': list(budget), 'seed': seed,
                         'draws': draws, 'search': SEARCH, 'vehicles': names,
                         'lag_airframe': LAG_AIRFRAME},
            'training_set': {v: [[c.name, c.description] for c in training_set(v)]
                             for v in names},
            'scenarios': [[c.name, c.description, c.vehicle] for c in test],
            'tuned': tuned, 'training': training, 'table': table,
            'seconds': {'run': round(time.perf_counter() - t0, 1), 'workers': workers,
                        'jobs': [[v, n, round(s, 1)] for (v, n), s in jobs]}}


DTDO_VARIANTS = ('dtdo', 'dtdo_q', 'dtdo_default')
BASELINES = ('pid', 'indi', 'ladrc')
TICKED = tuple(b + TICK for b in BASELINES)  # on stream cases: the tick-tuned baselines
PID_PAPER_FAULT_GOAL = 1.05e-3  # rad: a hand-set PX4-structured PID's worst axis there
RUNTIME_GOAL = 600.0  # s: the whole regeneration, on two cores


def _fault_scenarios(results):
    return [s[0] for s in results['scenarios']
            if s[0] in FAULT_SCENARIOS or s[0].startswith('airframe_')]


def _admissible(results, name):
    """Tell whether ``name`` was tuned (or shipped) within the rules on every vehicle."""
    return all(t[name]['admissible'] for t in results['tuned'].values() if name in t)


SHIPPED = 'dtdo_default'  # what `ros2 run dtdo_attitude controller` flies, untuned


def best_variant(results):
    """
    Return the DTDO configuration the goals are held to: the shipped one, untuned.

    ``dtdo_default`` is the node as it ships (``gains: auto`` from an airframe
    file's physics, the node's values on the paper's model); the tuned variants
    stand beside it in the ratio table.
    """
    return SHIPPED if SHIPPED in results['table'] else DTDO_VARIANTS[0]


def _opponents(results, scenario):
    """Return the baselines flown on ``scenario``: the tuned ones and its vehicle's anchors."""
    t = results['table']
    return [b for b in (*BASELINES, *TICKED, *ANCHORS) if scenario in t.get(b, {})]


def ratio(results, scenario, variant):
    """
    Return ``(best baseline, ratio, low, high)`` on ``scenario`` for a DTDO ``variant``.

    ``ratio`` is the best baseline's RMS over the variant's (noise draw 0);
    ``low`` and ``high`` the least and largest such ratio over the noise draws,
    the best baseline taken per draw.
    """
    t = results['table']
    opp = _opponents(results, scenario)
    base = min(opp, key=lambda b: t[b][scenario]['rms'])
    r = t[base][scenario]['rms'] / t[variant][scenario]['rms']
    mine = t[variant][scenario].get('rms_seeds', [t[variant][scenario]['rms']])
    per = [min(t[b][scenario].get('rms_seeds', [t[b][scenario]['rms']])[i] for b in opp) / m
           for i, m in enumerate(mine)]
    return base, r, min(per), max(per)


def goals(results):
    """Return the goal checks as ``[(text, met)]`` (the issue's benchmark targets)."""
    t = results['table']
    best = best_variant(results)
    out = []
    pid = t['pid']['paper_fault']['rms']
    out.append((f'paper_fault: the tuned pid at or below {PID_PAPER_FAULT_GOAL:.3g} rad '
                f'(worst axis): {pid:.3g}', pid <= PID_PAPER_FAULT_GOAL))
    for s in _fault_scenarios(results):
        base, r, lo, hi = ratio(results, s, best)
        out.append((f'{s}: {best} RMS >= 2x lower than the best baseline ({base}): '
                    f'ratio {r:.2f}x (draws {lo:.2f}-{hi:.2f})', lo >= 2.0))
    for s in NOISE_SCENARIOS:
        base, r, lo, hi = ratio(results, s, best)
        out.append((f'{s}: {best} at or below the best baseline ({base}): ratio {r:.2f}x '
                    f'(draws {lo:.2f}-{hi:.2f})', lo >= 1.0))
    div = [s for s, row in t[best].items() if row['diverged']]
    out.append((f'no divergence of {best} in any test scenario' +
                (f' (diverged: {", ".join(div)})' if div else ''), not div))
    took = results.get('seconds', {}).get('total')
    if took is not None:  # recorded since the runs were scheduled per controller
        rec = results['seconds']
        out.append((f'`dtdo bench controllers` under {RUNTIME_GOAL / 60:g} minutes on two '
                    f'cores: {took / 60:.1f} min ({rec["workers"]} processes, '
                    f'{rec.get("machine", "machine not recorded")})', took < RUNTIME_GOAL))
    return out


def regenerate(root, seed=1, budget=BUDGET):
    """Run everything and write ``benchmarks/results.json``, the plots and BENCHMARKS.md."""
    from .render import plots
    from .sitl import machine
    from .twins import measure

    t0 = time.perf_counter()
    results = run(seed, budget)
    t1 = time.perf_counter()
    results['twins'] = measure()
    t2 = time.perf_counter()
    folder = os.path.join(root, 'benchmarks')
    os.makedirs(folder, exist_ok=True)
    paths = [os.path.relpath(q, root) for q in plots(results, folder, seed)]
    took = results['seconds']
    took['twins'], took['plots'] = round(t2 - t1, 1), round(time.perf_counter() - t2, 1)
    took['total'] = round(time.perf_counter() - t0, 1)
    took['machine'] = machine()
    _write_results(results, root, paths)
    package = os.path.join(root, 'dtdo_attitude', 'bench')
    if os.path.isdir(package):  # the source tree: refresh the gains the CLI ships
        write_tuned_gains(results, os.path.join(package, TUNED_GAINS_FILE))
    return results


def _write_results(results, root, plot_paths):
    """Write ``benchmarks/results.json`` and render BENCHMARKS.md from it (and the SITL runs)."""
    from . import sitl
    from .render import render_markdown

    with open(os.path.join(root, 'benchmarks', 'results.json'), 'w', encoding='utf-8') as fh:
        json.dump(results, fh, indent=1, sort_keys=True)
    with open(os.path.join(root, 'BENCHMARKS.md'), 'w', encoding='utf-8') as fh:
        fh.write(render_markdown(results, plot_paths, sitl.on_record(root)))


def rerender(root):
    """Render BENCHMARKS.md again from the recorded results (a SITL run was added)."""
    with open(os.path.join(root, 'benchmarks', 'results.json'), encoding='utf-8') as fh:
        results = json.load(fh)
    _write_results(results, root, plot_paths())


def plot_paths():
    """Return the plots BENCHMARKS.md shows, relative to the repository."""
    cases = [f'benchmarks/case_{c.name}.png' for c in test_set()]
    return ['benchmarks/rms_by_scenario.png', *cases]


def record_twins(root, repeats=2000):
    """Time the kernels kept twice into the recorded results; re-render BENCHMARKS.md."""
    from .twins import measure

    with open(os.path.join(root, 'benchmarks', 'results.json'), encoding='utf-8') as fh:
        results = json.load(fh)
    results['twins'] = measure(repeats)
    _write_results(results, root, plot_paths())
    return results['twins']


TUNED_GAINS_FILE = 'tuned_gains.json'


def write_tuned_gains(results, path):
    """Write ``{vehicle: {controller: gains}}`` of a benchmark run (package data of the CLI)."""
    gains = {v: {k: row['gains'] for k, row in tuned.items()}
             for v, tuned in results['tuned'].items()}
    with open(path, 'w', encoding='utf-8') as fh:
        json.dump({'seed': results['protocol']['seed'], 'gains': gains}, fh, indent=1,
                  sort_keys=True)
        fh.write('\n')


def tuned_gains(vehicle='paper'):
    """Return ``vehicle``'s benchmark-tuned gains installed with the package (``{}`` if absent)."""
    path = os.path.join(os.path.dirname(os.path.abspath(__file__)), TUNED_GAINS_FILE)
    try:
        with open(path, encoding='utf-8') as fh:
            return json.load(fh)['gains'].get(vehicle or 'paper', {})
    except (OSError, KeyError, ValueError, AttributeError):
        return {}


def observer_tradeoff(bandwidths=(0.0, 40.0, 20.0, 10.0, 5.0, 2.0), a1=D.NODE_A1[0],
                      zeta=D.NODE_ZETA[0], seed=1):
    """
    Return the Q-filter trade-off rows: noise against fault tracking, per bandwidth (Hz).

    Each row: the post-event RMS (worst axis, rad) at 1 mrad / 10 mrad/s noise
    without a fault, and on the paper's fault without noise (both 30 s, event
    at 10 s, continuous plant, |U| <= 30), the spectral radius and the delay
    margin (T0) by the linear analysis, for the node's gains by default.
    """
    from ..core.controller import DtdoGains
    from ..analysis.stability import analyze, delay_margin
    from .baselines import BatchDtdo

    model = QuadModel()
    cond = Conditions.concat([
        Conditions.nominal(1, fault_onset=FAULT_TIME, noise_angle=1e-3, noise_rate=1e-2),
        Conditions.nominal(1, fault_onset=FAULT_TIME, fault_type=ADDITIVE,
                           fault_magnitude=[[5.0, 5.0, 5.0]])])
    rows = []
    for bw in bandwidths:
        g = DtdoGains(a1=(a1,) * 3, zeta=(zeta,) * 3, discretization='zoh',
                      observer_bandwidth=bw)
        res = simulate_batch(BatchDtdo(model, a1, zeta, observer_bandwidth=bw), model, cond,
                             DURATION, command_limit=COMMAND_LIMIT, seed=seed)
        rows.append({'observer_bandwidth_hz': bw, 'noise_1mrad_rms': float(res.rms_post[0].max()),
                     'paper_fault_rms': float(res.rms_post[1].max()),
                     'paper_fault_peak': float(res.peak_post[1].max()),
                     'spectral_radius': analyze(model, g, 'zoh').spectral_radius,
                     'delay_margin_t0': delay_margin(model, g, 'zoh')})
    return rows
