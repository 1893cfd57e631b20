"""
A plant as a real-time loop sees it: commands that take effect when they arrive, an Imu with its own timing.

:class:`ImuStream` integrates a one-run plant exactly from one event to the
next: a command taking effect, a measurement. Each sample is the plant's state
at the sample's own instant (:class:`~dtdo_attitude.sim.sensor.ImuTiming`:
rate, jitter, drops, latency, bursts) with the configured sensor noise, and is
delivered at its delivery instant, stamped with the instant it was measured.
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

    """

    def __init__(self, plant, timing=TimingSpec(), noise=None, seed=0, gaps=()):
        self.plant = plant
        self.noise = noise
        self.gaps = tuple(gaps)
        self.sensor = ImuTiming(timing, seed, start=plant.time)
        self.u = (0.0, 0.0, 0.0)
        self._pending = []  # (time, command) not yet in effect, in time order
        self.taken = 0

    @property
    def time(self):
        """Return the plant's time (s)."""
        return self.plant.time

    def command(self, at, u):
        """Fly ``u`` from plant time ``at`` on (now, if ``at`` has passed)."""
        at = max(float(at), self.plant.time)
        self._pending = [(t, c) for t, c in self._pending if t < at]
        self._pending.append((at, tuple(u)))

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
        Integrate to plant time ``target``, switching commands and measuring on the way.

        ``on_step(time)`` is called after each piece (the caller's fault watch).
        """
        plant, sensor, pending = self.plant, self.sensor, self._pending
        while True:
            t = plant.time
            nxt = min(target, pending[0][0] if pending else math.inf, sensor.next_instant())
            if nxt > t + 1e-12:
                plant.advance(self.u, nxt - t)
                if on_step is not None:
                    on_step(plant.time)
            if pending and pending[0][0] <= plant.time + 1e-12:
                self.u = pending.pop(0)[1]
                continue
            instant = sensor.next_instant()
            if instant <= plant.time + 1e-12:
                sensor.capture(instant, self._sample(instant))
                continue
            if plant.time >= target - 1e-12:
                return

    def due(self, t):
        """Return the samples ``(instant, quaternion, body rates)`` delivered by plant time ``t``."""
        return [s for s in self.sensor.due(t) if s is not None]
