"""
The live loop offline: the node's own tick against a simulated plant, sensor and clock.

:func:`fly` runs :class:`~dtdo_attitude.live.control_loop.ControlLoop`, the
object the ROS node ticks, against a scenario's plant with the Imu timing real
stacks deliver (:class:`~dtdo_attitude.sim.sensor.ImuTiming`: rate, phase,
jitter, drops, bursts, latency), a tick with its own phase and jitter, a
transport delay for each command, and Imu gaps. It is event driven: the plant
is integrated exactly from one event (a measurement, a tick, a command taking
effect) to the next. Errors are taken from the plant's truth and the reference
at the plant's time, never from the controller's view of itself.

Deterministic for a seed, and about real time x 20 on one core: it is what
``dtdo bench timing`` and the tests of sample-time handling fly.
"""

import math
from dataclasses import dataclass, field

import numpy as np

from ..core.euler import quaternion_from_euler, wrapped
from ..live.control_loop import ControlLoop, Flag, LoopOptions
from ..sim import build
from ..sim.plants import EulerPlant
from ..sim.sensor import TimingSpec
from ..sim.stream import ImuStream, truth

EPOCH_NS = 1_800_000_000 * 10 ** 9  # stamps look like ROS time (ns since the epoch)


@dataclass(frozen=True)
class LiveResult:
    """
    One flight of :func:`fly`, per tick (arrays (ticks,) or (ticks, 3)).

    Attributes
    ----------
    t : tick times (s).
    attitude : the plant's true Euler angles at the tick (rad).
    reference : the reference at the tick (rad).
    torque : the torque the tick commanded (N m).
    flag : the tick's :class:`~dtdo_attitude.live.control_loop.Flag`.
    samples : Imu samples delivered to the tick.
    diverged : the plant left its bounds.
    fault_time : the fault onset (s) or None.
    imu_t, imu_w : every Imu sample delivered: its stamp (s) and body rates (rad/s).
    excitation : the identification signal inside each tick's torque (N m; zeros without).

    """

    t: np.ndarray
    attitude: np.ndarray
    reference: np.ndarray
    torque: np.ndarray
    flag: np.ndarray
    samples: np.ndarray
    diverged: bool
    fault_time: float = None
    loop: object = field(default=None, repr=False, compare=False)
    imu_t: np.ndarray = field(default=None, repr=False, compare=False)
    imu_w: np.ndarray = field(default=None, repr=False, compare=False)
    excitation: np.ndarray = field(default=None, repr=False, compare=False)

    @property
    def error(self):
        """
        Give the true tracking error per tick in rad, each angle wrapped to (-pi, pi].

        A whole turn of one Euler angle is the same attitude (the paper's Euler-angle
        plants count turns; a rigid body's continuous extraction does too).
        """
        e = self.attitude - self.reference
        return wrapped(e)

    def error_angle(self, reference):
        """Return the angle (rad) from ``reference`` (x, y, z, w) to the truth, per tick."""
        from ..core.recovery import error_angle
        return np.array([error_angle(quaternion_from_euler(*a), reference)
                         for a in self.attitude])

    def rms_after(self, t_from):
        """Return the per-axis RMS of the true error from ``t_from`` on (inf if diverged)."""
        if self.diverged:
            return np.full(3, math.inf)
        e = self.error[self.t >= t_from]
        return np.sqrt(np.mean(e * e, axis=0))

    def peak_after(self, t_from):
        """Return the per-axis largest |true error| from ``t_from`` on (inf if diverged)."""
        if self.diverged:
            return np.full(3, math.inf)
        return np.max(np.abs(self.error[self.t >= t_from]), axis=0)


def fly(scenario, timing=TimingSpec(), options=LoopOptions(), seed=0, duration=None,
        tick_phase=0.0037, tick_jitter=0.0, transport=0.0005, gaps=(), controller=None,
        reference=None, noise=None):
    """
    Fly ``scenario`` through the live tick; return a :class:`LiveResult`.

    Parameters
    ----------
    scenario : Scenario
        Plant, model, gains, reference, fault, disturbance and noise.
    timing : TimingSpec
        The Imu stream (rate, latency, jitter, drops, bursts).
    options : LoopOptions
        The node options of the tick.
    seed : int
        Seeds the Imu timing and the tick jitter.
    duration : float, optional
        Default: the scenario's.
    tick_phase : float
        Offset of the tick grid from the Imu's (s): the two are not synchronised.
    tick_jitter : float
        Each tick is late by up to this (s, uniform).
    transport : float
        From a tick to its command taking effect on the plant (s).
    gaps : sequence of (start, length)
        Imu outages (s): samples measured in them are never delivered.
    controller : callable, optional
        ``controller(loop)`` hook run after the loop is built (tests swap parts).
    reference : Reference, optional
        Flown instead of the scenario's (a recorded one, say).
    noise : SensorNoise, optional
        The Imu's noise instead of the scenario's (one whose axes differ, say).

    """
    model, t0 = scenario.model, scenario.model.sample_period
    duration = scenario.duration if duration is None else duration
    plant = build.plant(scenario)
    paper = isinstance(plant, EulerPlant)
    loop = ControlLoop(model, scenario.gains, options)
    if controller is not None:
        controller(loop)
    reference = build.reference(scenario.reference) if reference is None else reference
    rng = np.random.default_rng(seed + 7919)
    noise = build.noise(scenario) if noise is None else noise
    stream = None if paper else ImuStream(plant, timing, noise, seed, gaps)
    n_ticks = int(round(duration / t0))
    out = {k: np.zeros((n_ticks, 3)) for k in ('attitude', 'reference', 'torque', 'excitation')}
    imu = []
    flags, counts = np.zeros(n_ticks, dtype=int), np.zeros(n_ticks, dtype=int)
    diverged = False
    stepped = [(tick_phase, *truth(plant)[:2])]  # the paper's plant: measured at each tick
    for k in range(n_ticks):
        tick = k * t0 + tick_phase + (float(rng.uniform(0.0, tick_jitter)) if tick_jitter else 0.0)
        if stream is not None:
            stream.advance_to(tick)
        if plant.out_of_bounds()[0]:
            diverged, n_ticks = True, k
            break
        att = truth(plant)[2]
        ref = reference.sample(k * t0 + tick_phase if paper else tick)[0]
        now_ns = EPOCH_NS + int(round(tick * 1e9))
        delivered = stepped if paper else stream.due(tick)
        samples = [(EPOCH_NS + int(round(t * 1e9)), q, w, tick) for t, q, w in delivered
                   if not (paper and any(a <= t < a + g for a, g in gaps))]
        res = loop.step(tick, now_ns, samples, [(now_ns, ref, tick)])
        imu.extend((t, *w) for t, _, w in delivered)
        if res.excitation is not None:
            out['excitation'][k] = res.excitation
        out['attitude'][k], out['reference'][k] = att, ref
        out['torque'][k], flags[k], counts[k] = res.torque, int(res.flag), len(samples)
        command = model.command_from_torque(res.torque)
        if paper:  # the paper's plant steps once per command; its state is X(k+1) at the next tick
            plant.advance(command)
            stepped = [((k + 1) * t0 + tick_phase, *truth(plant)[:2])]
        else:
            stream.command(tick + transport, command)
    cut = slice(0, n_ticks)
    imu = np.array(imu).reshape(-1, 4)
    return LiveResult(np.arange(n_ticks) * t0 + tick_phase, out['attitude'][cut],
                      out['reference'][cut], out['torque'][cut], flags[cut], counts[cut],
                      diverged, scenario.fault_time, loop, imu[:, 0], imu[:, 1:],
                      out['excitation'][cut])


__all__ = ['EPOCH_NS', 'Flag', 'LiveResult', 'fly']
