"""
When an Imu measures and when its samples reach the controller: the timing real stacks deliver.

PX4 streams odometry over uXRCE-DDS at up to 100 Hz, unsynchronised with any
ROS tick; a driver delivers gyro samples late, in bursts, or not at all.
:class:`ImuTiming` draws, seeded, the instant of every sample and the instant
it is delivered:

- ``rate`` (Hz): the nominal sample rate, slot i at ``start + i / rate``;
- ``jitter`` (s): each sample falls uniformly in ``[slot, slot + jitter)``
  (up to one period keeps the order);
- ``drop`` (probability): a sample is lost;
- ``latency`` (s): from the measurement to the delivery;
- ``burst`` (samples): samples are held and delivered together, ``burst`` at
  a time, at the delivery instant of the last of them.

The header stamp of a sample is its measurement instant, never its delivery
(DESIGN.md section 7). ``quad_plant_sim`` and the offline live loop
(:mod:`dtdo_attitude.bench.liveloop`) use the same schedule.
"""

from collections import deque
from dataclasses import dataclass

import numpy as np

from ..core.exceptions import ParameterError
from ..core.validation import positive


@dataclass(frozen=True)
class TimingSpec:
    """The Imu timing parameters (``imu_rate``, ``imu_latency`` ... of ``quad_plant_sim``)."""

    rate: float = 1000.0
    latency: float = 0.0
    jitter: float = 0.0
    drop: float = 0.0
    burst: int = 1

    def __post_init__(self):
        positive('imu_rate', self.rate)
        positive('imu_latency', self.latency, allow_zero=True)
        positive('imu_jitter', self.jitter, allow_zero=True)
        if not 0.0 <= float(self.drop) < 1.0:
            raise ParameterError(f'imu_drop: expected a probability in [0, 1), got {self.drop!r}')
        if int(self.burst) != self.burst or self.burst < 1:
            raise ParameterError(f'imu_burst: expected a whole number >= 1, got {self.burst!r}')

    @property
    def ideal(self):
        """Tell whether every sample is delivered at its nominal slot, at once."""
        return not (self.latency or self.jitter or self.drop) and self.burst == 1


class ImuTiming:
    """
    The sample instants and delivery instants of one Imu stream (seconds of plant time).

    Call :meth:`next_instant` for when to measure next, :meth:`capture` with the
    measurement taken then, and :meth:`due` for what is delivered by a time.
    """

    def __init__(self, spec=TimingSpec(), seed=0, start=0.0):
        self.spec = spec
        self._rng = np.random.default_rng(seed)
        self._start = float(start)
        self._slot = 0
        self._queue = deque()   # (delivery, payload), delivery order
        self._held = []         # samples of an incomplete burst
        self.dropped = 0
        self._next = self._draw()

    def _draw(self):
        s = self.spec
        while True:
            t = self._start + self._slot / s.rate
            self._slot += 1
            if s.jitter:
                t += float(self._rng.uniform(0.0, s.jitter))
            if s.drop and float(self._rng.random()) < s.drop:
                self.dropped += 1
                continue
            return t

    def next_instant(self):
        """Return when the next (kept) sample is measured."""
        return self._next

    def capture(self, instant, payload):
        """Record the sample measured at ``instant``; draw the next one."""
        s = self.spec
        self._held.append((instant + s.latency, payload))
        if len(self._held) >= s.burst:
            release = self._held[-1][0]
            self._queue.extend((release, p) for _, p in self._held)
            self._held = []
        self._next = self._draw()

    def due(self, t):
        """Return the payloads delivered by ``t``, in order."""
        out = []
        q = self._queue
        while q and q[0][0] <= t + 1e-12:
            out.append(q.popleft()[1])
        return out
