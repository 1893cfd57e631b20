"""
A plant as a real-time loop sees it: commands acting when they arrive, an Imu with its own timing.

:class:`ImuStream` integrates a one-run plant in whole physics steps (1 ms by
default: one RK4 step each, a cached plan): a command takes effect from the
first step boundary at or after its arrival, and each sample is the plant's
state at the first step boundary at or after its instant
(:class:`~dtdo_attitude.sim.sensor.ImuTiming`: rate, jitter, drops, latency,
bursts), with the configured sensor noise, stamped with that boundary (the
instant the state is of) and delivered at its delivery instant. The stamps are
exact for the state they carry; commands act at most one step late.
``quad_plant_sim`` runs it on the steady clock; the offline live loop
(:func:`dtdo_attitude.bench.liveloop.fly`) on simulated time. Times are plant
seconds.
"""

import math

from ..core.euler import euler_rates_to_body, quaternion_from_euler
from .sensor import ImuTiming, TimingSpec


def truth(plant):
    """Return ``(unit quaternion xyzw, body rates, ZYX Euler angles)`` of a one-run plant now."""
    att = tuple(float(a) for a in plant.attitude[0])
    if hasattr(plant, 'latest'):  # the rigid body: its own quaternion and body rates
        q, body = plant.latest()
        return tuple(q), tuple(body), att
    return (quaternion_from_euler(*att),
            euler_rates_to_body(att, tuple(float(r) for r in plant.rates[0])), att)


class ImuStream:
    """
    Integrate ``plant`` event by event; measure it on the Imu's own schedule.

    Parameters
    ----------
    plant
        A one-run plant (continuous or rigid body) at its initial state.
    timing : TimingSpec
        The Imu's rate, jitter, drops, latency and bursts.
    noise : SensorNoise, optional
        Added to each sample's Euler angles and body rates (counter-based: sample k).
    seed : int
        Seeds the timing's draws.
    gaps : sequence of (start, length)
        Outages (s): samples measured in them are never delivered.
    step : float, optional
        The whole physics step (s): the plant's ``whole_step`` where it has one
        (a plant too costly to step every millisecond), else 1 ms.

    """

    def __init__(self, plant, timing=TimingSpec(), noise=None, seed=0, gaps=(), step=None):
        self.plant = plant
        self.step = float(getattr(plant, 'whole_step', 1e-3) if step is None else step)
        self.noise = noise
        self.gaps = tuple(gaps)
        self.sensor = ImuTiming(timing, seed, start=plant.time)
        self.u = (0.0, 0.0, 0.0)
        self._pending = []  # (time, command) not yet in effect, in time order
        self.taken = 0

    @property
    def time(self):
        """Give the plant's clock, in seconds."""
        return self.plant.time

    def command(self, at, u):
        """
        Fly ``u`` from plant time ``at`` on (now, if ``at`` has passed).

        Returns the plant time it acts from: the first step boundary at or after ``at``.
        """
        at = max(float(at), self.plant.time)
        self._pending = [(t, c) for t, c in self._pending if t < at]
        self._pending.append((at, tuple(u)))
        steps = math.ceil((at - self.plant.time - 1e-9) / self.step)
        return self.plant.time + max(steps, 0) * self.step

    def hold(self, u):
        """Fly ``u`` from now on, dropping any command not yet in effect (the dead-man)."""
        self._pending, self.u = [], tuple(u)

    def _sample(self, instant):
        q, body, att = truth(self.plant)
        if self.noise is not None and self.noise.active:
            na, nr = (v[0].tolist() for v in self.noise.sample(self.taken))
            q = quaternion_from_euler(*(att[j] + na[j] for j in range(3)))
            body = tuple(body[j] + nr[j] for j in range(3))
        self.taken += 1
        if any(a <= instant < a + w for a, w in self.gaps):
            return None
        return instant, q, body

    def advance_to(self, target, on_step=None):
        """
        Integrate whole steps up to plant time ``target``, switching commands and measuring.

        The part of ``target`` short of a whole step waits for the next call.
        ``on_step(time)`` is called after each step (the caller's fault watch).
        """
        plant, sensor, pending, h = self.plant, self.sensor, self._pending, self.step
        while True:
            t = plant.time
            while pending and pending[0][0] <= t + 1e-9:  # from this boundary on
                self.u = pending.pop(0)[1]
            while sensor.next_instant() <= t + 1e-9:  # measured at this boundary
                sensor.capture(t, self._sample(t))
            if t + h > target + 1e-9:
                return
            plant.advance(self.u, h)
            if on_step is not None:
                on_step(plant.time)

    def due(self, t):
        """Return the samples ``(instant, quaternion, body rates)`` delivered by time ``t``."""
        return [s for s in self.sensor.due(t) if s is not None]
