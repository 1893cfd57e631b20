"""
Closed-loop simulation of many runs at once (benchmarks, Monte Carlo, tuning).

All n runs share the reference (the paper's erf profile by default), the
control period and the controller type; each run has its own conditions
(:class:`Conditions`): fault type, onset, magnitude and time constant, torque
step, disturbance amplitude, sensor noise, input delay, inertia mismatch.
The plant, faults, disturbances, noise and delay line are the same objects
:func:`~dtdo_attitude.sim.simulate.simulate` uses, with n runs: a one-run
batch reproduces ``dtdo sim`` to 1e-12 (tested). Figures are accumulated on
line (no (n, k, 3) history unless asked), so 10 000 runs fit in memory.
"""

from collections import deque
from dataclasses import dataclass, field

import numpy as np

from ..core.exceptions import ScenarioError
from ..core.model import QuadModel
from ..params.table import FAULT_TYPES
from .disturbances import DisturbanceSum, SinusoidalDisturbance, StepTorqueDisturbance
from .faults import AdditiveFault, FaultChain, LossOfEffectiveness, NoFault, StuckActuator
from .noise import SensorNoise
from .plants import ContinuousPlant, InputDelay
from .rigid_body import RigidBodyPlant, RotorFault
from .sensor import ImuTiming
from .references import ErfReference

NONE, ADDITIVE, LOSS, STUCK = range(4)
FAULT_CODES = dict(zip(FAULT_TYPES, (NONE, ADDITIVE, LOSS, STUCK)))
RECOVERY_BAND = 1e-3  # rad: "back within 1 mrad"


@dataclass
class Conditions:
    """
    Per-run conditions, arrays of length n (vectors (n, 3)).

    Attributes
    ----------
    fault_type : int array
        :data:`NONE`, :data:`ADDITIVE`, :data:`LOSS` or :data:`STUCK`.
    fault_onset : array (s)
    fault_magnitude : (n, 3) array
        additive mu (control units), lost fraction, or the stuck value.
    fault_axes : (n, 3) bool array
    fault_time_constant : array (s), 0 = step.
    step_torque : (n, 3) array
        Constant disturbance in control units from ``fault_onset``.
    disturbance_amplitude : array
        Amplitude of each of the paper's two sines (paper 0.002).
    noise_angle, noise_rate : arrays (rad, rad/s) std.
    delay : array, input delay in units of T0 (exact, sub-sample).
    inertia_scale : array, true / model inertia.
    run_id : int array, keys the counter-based noise.

    """

    fault_type: np.ndarray
    fault_onset: np.ndarray
    fault_magnitude: np.ndarray
    fault_axes: np.ndarray
    fault_time_constant: np.ndarray
    step_torque: np.ndarray
    disturbance_amplitude: np.ndarray
    noise_angle: np.ndarray
    noise_rate: np.ndarray
    delay: np.ndarray
    inertia_scale: np.ndarray
    run_id: np.ndarray = None
    rotor_loss: np.ndarray = None

    def __post_init__(self):
        if self.run_id is None:
            self.run_id = np.zeros(len(self.fault_type), dtype=np.int64)
        if self.rotor_loss is None:
            self.rotor_loss = np.zeros((len(self.fault_type), 4))

    @property
    def n(self):
        """Return the number of runs."""
        return len(self.fault_type)

    @classmethod
    def nominal(cls, n, **changes):
        """Return paper disturbances, no fault, noise or delay, exact model; then ``changes``."""
        base = dict(fault_type=np.zeros(n, dtype=int), fault_onset=np.full(n, 10.0),
                    fault_magnitude=np.zeros((n, 3)), fault_axes=np.ones((n, 3), dtype=bool),
                    fault_time_constant=np.ones(n), step_torque=np.zeros((n, 3)),
                    disturbance_amplitude=np.full(n, 0.002), noise_angle=np.zeros(n),
                    noise_rate=np.zeros(n), delay=np.zeros(n), inertia_scale=np.ones(n),
                    run_id=np.zeros(n, dtype=np.int64), rotor_loss=np.zeros((n, 4)))
        for k, v in changes.items():
            base[k] = np.broadcast_to(np.asarray(v), np.shape(base[k])).copy()
        return cls(**base)

    @classmethod
    def from_scenario(cls, scenario):
        """
        Return the one-run conditions of a continuous-plant scenario.

        Raises ScenarioError for what the batch engine does not model (the
        Euler plant, unequal sine amplitudes, other sine frequencies, an
        initial state away from rest).
        """
        from ..core import defaults as D

        s, d, f = scenario, scenario.disturbance, scenario.fault
        if s.plant not in ('continuous', 'rigid_body'):
            raise ScenarioError(f'plant: the batch engine runs the continuous or rigid_body '
                                f'plant, got {s.plant!r}')
        if (d.amplitudes[0] != d.amplitudes[1] or tuple(d.omegas) != D.DISTURBANCE_OMEGAS
                or d.d1 != d.d2 or any(s.initial.attitude) or any(s.initial.rates)):
            raise ScenarioError('disturbance/initial state: the batch engine models the '
                                "paper's sines with one amplitude, both channels, from rest")
        kind = FAULT_CODES[f.type] if f.active else NONE
        amp = d.amplitudes[0] if d.enabled and d.d1 and not any(d.step) else 0.0
        return cls.nominal(1, fault_type=kind, fault_onset=max(f.onset_time, 0.0),
                           fault_magnitude=[f.magnitude], fault_axes=[f.axes],
                           fault_time_constant=f.time_constant, step_torque=[d.step],
                           disturbance_amplitude=amp, noise_angle=s.noise_angle_std,
                           noise_rate=s.noise_rate_std, delay=s.input_delay,
                           inertia_scale=s.inertia_scale, rotor_loss=[s.rotor_loss])

    def take(self, idx):
        """Return the conditions of runs ``idx``."""
        return Conditions(**{k: getattr(self, k)[idx] for k in self.__dataclass_fields__})

    @staticmethod
    def concat(parts):
        """Concatenate several Conditions."""
        return Conditions(**{k: np.concatenate([getattr(p, k) for p in parts])
                             for k in Conditions.__dataclass_fields__})

    def fault(self):
        """Return the per-run fault: each run's type active, the others never."""
        def onset(code):
            return np.where(self.fault_type == code, self.fault_onset, np.inf)

        mag = self.fault_magnitude * self.fault_axes
        kinds = set(self.fault_type.tolist())
        chain = []  # only the fault types some run has: 10 000 runs pay for no others
        if ADDITIVE in kinds:
            chain.append(AdditiveFault(mag, onset(ADDITIVE), self.fault_time_constant))
        if LOSS in kinds:
            chain.append(LossOfEffectiveness(np.where((self.fault_type == LOSS)[:, None],
                                                      mag, 0.0), onset(LOSS)))
        if STUCK in kinds:
            chain.append(StuckActuator(self.fault_magnitude, self.fault_axes, onset(STUCK)))
        return FaultChain(tuple(chain)) if chain else NoFault()

    def rotor_fault(self):
        """Return the per-run rotor loss from the fault onset, or None without one."""
        if not np.any(self.rotor_loss):
            return None
        return RotorFault(self.rotor_loss, onset=self.fault_onset)

    def disturbance(self, beta):
        """Return the per-run disturbance: the paper's sines plus the torque step."""
        parts = []
        if np.any(self.disturbance_amplitude != 0.0):
            parts.append(SinusoidalDisturbance(np.stack([self.disturbance_amplitude] * 2, 1)))
        if np.any(self.step_torque != 0.0):
            parts.append(StepTorqueDisturbance(self.step_torque, beta, self.fault_onset))
        return DisturbanceSum(tuple(parts))


@dataclass
class BatchResult:
    """
    Figures per run (arrays of length n; vectors (n, 3)), rad unless noted.

    ``recovery_time`` is the time after the onset until the error stays within
    1 mrad (inf if it never does, nan without a fault window).
    ``saturated_fraction`` is the fraction of control periods with at least
    one axis at the command limit, or with a command the controller cut to what
    the rotors deliver together.
    """

    rms_pre: np.ndarray
    rms_post: np.ndarray
    peak_post: np.ndarray
    recovery_time: np.ndarray
    peak_command: np.ndarray
    diverged: np.ndarray
    steps: int
    history: dict = field(default_factory=dict)
    saturated_fraction: np.ndarray = None


def _reference_table(reference, k_total, t0):
    t = np.arange(k_total + 3) * t0
    s = [reference.sample(x) for x in t]
    return np.array([a for a, _ in s]), np.array([r for _, r in s])


def simulate_batch(controller, model: QuadModel, cond: Conditions, duration=30.0,
                   reference=None, command_limit=30.0, integration_step=1e-3, seed=0,
                   history=False, airframe=None, imu=None):
    """
    Run ``controller`` (a :class:`~dtdo_attitude.bench.baselines.BatchController`) on n runs.

    Parameters
    ----------
    controller : BatchController
        Shared by all runs (its gains may be per-run arrays).
    model : QuadModel
        The controller's model; the plant's inertia is scaled per run.
    cond : Conditions
        Per-run conditions.
    duration : float
        Simulated time (s).
    reference : Reference, optional
        Shared by all runs; the paper's erf profile by default.
    command_limit : float or (3,)
        Per-axis |U| saturation (control units), the same for every controller.
    integration_step : float
        Largest RK4 step (s).
    seed : int
        Seed of the sensor noise (combined with each run's ``run_id``).
    history : bool
        Keep the (k, n, 3) attitude error and command series (small n only).
    airframe : Airframe, optional
        Fly the rigid-body plant of this vehicle (its inertia scaled per run)
        instead of the continuous model.
    imu : (TimingSpec, seed, start), optional
        Measure through this Imu stream (:class:`~dtdo_attitude.sim.sensor.ImuTiming`,
        shared by the runs) instead of on the tick: each tick gets the newest sample
        delivered by then, the plant's state at its measurement instant (linear
        between the ticks), its noise drawn once per sample; a controller with a
        ``sample_instant`` attribute is told that instant (s). The node's tick feeds
        its DTDO the older samples of a tick too where they are at least a period
        apart (a burst); a stream with neither latency spread nor bursts never
        delivers such, since the samples due in one tick were measured within one
        period (every stream the benchmark flies).

    """
    with np.errstate(over='ignore', invalid='ignore'):  # diverging runs are caught below
        return _simulate(controller, model, cond, duration, reference, command_limit,
                         integration_step, seed, history, airframe, imu)


class _Sampler:
    """The newest delivered Imu sample at each tick: state at its instant, noise per sample."""

    def __init__(self, imu, noise):
        spec, seed, start = imu
        self.timing, self.noise = ImuTiming(spec, seed=seed, start=start), noise
        self.hist = deque(maxlen=256)  # (t, attitude, rates) of the recent ticks
        self.count, self.instant, self.sample = 0, None, None

    def _state_at(self, instant):
        hist = self.hist
        for (ta, a1, a2), (tb, b1, b2) in zip(reversed(list(hist)[:-1]), reversed(hist)):
            if ta <= instant <= tb:
                w = (instant - ta) / (tb - ta) if tb > ta else 1.0
                return a1 + w * (b1 - a1), a2 + w * (b2 - a2)
        return hist[0][1], hist[0][2]

    def at(self, t, x1, x2):
        """Return ``(attitude, rates, instant)`` the controller measures at tick ``t``."""
        self.hist.append((t, x1.copy(), x2.copy()))
        tm = self.timing
        while tm.next_instant() <= t + 1e-12:
            tm.capture(tm.next_instant(), tm.next_instant())
        due = tm.due(t)
        if due or self.sample is None:
            self.instant = due[-1] if due else t  # before the first: the state at rest
            m1, m2 = self._state_at(self.instant)
            na, nr = self.noise.sample(self.count)
            self.count += 1
            self.sample = (m1 + na, m2 + nr)
        return self.sample[0], self.sample[1], self.instant


def _simulate(controller, model, cond, duration, reference, command_limit, integration_step,
              seed, history, airframe, imu=None):
    n, t0 = cond.n, model.sample_period
    k_total = int(round(duration / t0))
    ref_a, ref_r = _reference_table(reference or ErfReference(), k_total, t0)
    if airframe is None:
        plant = ContinuousPlant(model, None, cond.fault(), integration_step, n,
                                cond.inertia_scale)
    else:
        plant = RigidBodyPlant(model, airframe, None, cond.fault(), cond.rotor_fault(),
                               integration_step, n, inertia_scale=cond.inertia_scale)
    plant.disturbance = cond.disturbance(plant.beta)
    noise = SensorNoise(cond.noise_angle, cond.noise_rate, seed, cond.run_id)
    sampler = None if imu is None else _Sampler(imu, noise)
    delay = InputDelay(cond.delay, n, t0)
    lim = np.broadcast_to(np.asarray(command_limit, dtype=float), (3,))
    controller.reset(n)
    sq_pre, sq_post = np.zeros((n, 3)), np.zeros((n, 3))
    n_pre, n_post = np.zeros((n, 1)), np.zeros((n, 1))
    peak_post, peak_u = np.zeros((n, 3)), np.zeros((n, 3))
    at_limit = np.zeros(n)
    last_out = np.full(n, -np.inf)
    dead = np.zeros(n, dtype=bool)
    hist_e, hist_u = ([], []) if history else (None, None)
    for k in range(k_total):
        t = k * t0
        x1, x2 = plant.attitude, plant.rates
        e = x1 - ref_a[k]
        post = t >= cond.fault_onset
        ae = np.abs(e)
        sq_pre += np.where(post[:, None], 0.0, e * e)
        sq_post += np.where(post[:, None], e * e, 0.0)
        n_pre += ~post[:, None]
        n_post += post[:, None]
        peak_post = np.where(post[:, None], np.maximum(peak_post, ae), peak_post)
        last_out = np.where(post & (ae.max(axis=1) > RECOVERY_BAND), t, last_out)
        if sampler is None:  # measured on the tick
            na, nr = noise.sample(k)
            m1, m2 = x1 + na, x2 + nr
        else:
            m1, m2, controller.sample_instant = sampler.at(t, x1, x2)
        u = controller.update(m1, m2, ref_a[k:k + 3][:, None, :], ref_r[k:k + 3][:, None, :])
        u = np.clip(np.nan_to_num(u, nan=0.0, posinf=lim.max(), neginf=-lim.max()), -lim, lim)
        controller.applied(u)
        peak_u = np.maximum(peak_u, np.abs(u))
        # At the limit: an axis at the engine's, or (a controller that knows the rotors) a
        # command it cut to what they deliver together, below each axis's own limit.
        at_limit += np.any(np.abs(u) >= lim * (1 - 1e-9), axis=1) | controller.cut
        if history:
            hist_e.append(e.copy())
            hist_u.append(u.copy())
        previous, current = delay.push(u)
        plant.advance(current, t0, previous, delay.switch)
        bad = plant.out_of_bounds()
        if bad.any():
            dead |= bad
            plant.freeze(bad)  # keeps the arithmetic of the dead runs finite
    end = k_total * t0
    with np.errstate(invalid='ignore', divide='ignore'):
        rms_pre = np.sqrt(sq_pre / n_pre)
        rms_post = np.sqrt(sq_post / n_post)
    rec = np.where(last_out < cond.fault_onset, 0.0, last_out + t0 - cond.fault_onset)
    rec = np.where(last_out >= end - t0, np.inf, rec)
    rec = np.where(n_post[:, 0] == 0, np.nan, rec)
    for arr in (rms_pre, rms_post, peak_post):
        arr[dead] = np.inf
    rec[dead] = np.inf
    steps = int(round(duration / integration_step)) * n  # 1 ms integration steps, all runs
    out = BatchResult(rms_pre, rms_post, peak_post, rec, peak_u, dead, steps,
                      saturated_fraction=at_limit / max(k_total, 1))
    if history:
        out.history = {'t': np.arange(k_total) * t0, 'error': np.array(hist_e),
                       'command': np.array(hist_u)}
    return out
