r"""
The commands a vehicle flew, as a function of time: piecewise constant, through a motor lag.

The discrete law assumes one command per period, applied at the sample. A live
loop does not sample on its ticks: the Imu arrives at its own rate and phase,
late, in bursts or not at all. To predict the state between two measurements,
or from the newest one to the tick, the model needs the input the vehicle felt
over exactly that interval. :class:`InputTimeline` keeps it: each command
:math:`U_i` acts from its time :math:`s_i` (the tick, plus the model's input
delay) until the next one, and the input the vehicle feels is the actuator
state :math:`x_3` of a first-order lag :math:`\tau`,

.. math::

    \dot x_3 = (U_i - x_3)/\tau, \qquad
    x_3(t) = U_i + \big(x_3(s_i) - U_i\big)\,e^{-(t - s_i)/\tau}, \quad s_i \le t < s_{i+1}

    \int_p^q x_3\,dt = U_i (q - p) + \big(x_3(p) - U_i\big)\,\tau\,
    \big(1 - e^{-(q - p)/\tau}\big)

(exact zero-order hold of the lag on any interval). With :math:`\tau = 0` the
felt input is the command itself. Over one whole period from a sample this is
the period average :math:`(1 - \gamma) U + \gamma x_3` of
:meth:`~dtdo_attitude.core.model.QuadModel.actuator_lag`.

Values are 3-tuples of floats (one vehicle) or arrays of runs x 3, through
:func:`~dtdo_attitude.core.vector.each`: the same code serves the node and the
batch engine. Times are integer nanoseconds.
"""

import math

from .vector import each


def _lagged(u, x0, decay):
    return u + (x0 - u) * decay


def _integrals(once, twice, u, x_p, width, tau, decay):
    """Add a segment's integral and double integral (from the interval's start) of x3."""
    lagging = (x_p - u) * tau
    part = u * width + lagging * (1.0 - decay)
    return (once + part, twice + once * width + u * (0.5 * width * width)
            + lagging * (width - tau * (1.0 - decay)))


class InputTimeline:
    """
    Commands applied over time and the lagged input they produced.

    Parameters
    ----------
    tau : float
        Actuator time constant (s), 0 for instant actuators.
    zero : tuple or ndarray
        The zero command: ``(0.0, 0.0, 0.0)`` for one vehicle, an array of zeros
        (runs, 3) for many; commands are of the same kind.
    horizon_ns : int
        Segments that ended more than this before the newest one are
        forgotten (the observer never looks back further than its last
        measurement, and a loop restarts it after a gap this long).

    """

    def __init__(self, tau=0.0, zero=(0.0, 0.0, 0.0), horizon_ns=2_000_000_000):
        self.tau = float(tau)
        self.zero = zero
        self.horizon_ns = int(horizon_ns)
        self.reset()

    def reset(self):
        """Forget every command: before the first one the input is zero."""
        self._starts = []   # s_i (ns)
        self._commands = []  # U_i
        self._lagged = []   # x3(s_i)

    def __len__(self):
        return len(self._starts)

    @property
    def last(self):
        """Return the newest command (zero before the first)."""
        return self._commands[-1] if self._commands else self.zero

    def _decay(self, dt_s):
        return math.exp(-dt_s / self.tau) if self.tau > 0.0 else 0.0

    def _segment(self, t_ns):
        """Return the index of the segment in force at ``t_ns`` (-1 before the first)."""
        starts = self._starts
        i = len(starts) - 1
        while i >= 0 and starts[i] > t_ns:
            i -= 1
        return i

    def lagged(self, t_ns):
        """Return the actuator state :math:`x_3` at ``t_ns`` (the input the vehicle feels)."""
        i = self._segment(t_ns)
        if i < 0:
            return self.zero
        u = self._commands[i]
        if self.tau == 0.0:
            return u
        return each(_lagged, u, self._lagged[i], self._decay((t_ns - self._starts[i]) * 1e-9))

    def apply(self, t_ns, command):
        """
        Record that ``command`` acts from ``t_ns`` on (until the next one).

        A command from before the newest one replaces the segments from its
        time on (a replay or a restart starts again from there).
        """
        t_ns = int(t_ns)
        x3 = self.lagged(t_ns)
        starts = self._starts
        while starts and starts[-1] >= t_ns:
            starts.pop()
            self._commands.pop()
            self._lagged.pop()
        starts.append(t_ns)
        self._commands.append(command)
        self._lagged.append(x3)
        cut = t_ns - self.horizon_ns
        if len(starts) > 1 and starts[1] <= cut:
            drop = 1
            while drop + 1 < len(starts) and starts[drop + 1] <= cut:
                drop += 1
            del starts[:drop], self._commands[:drop], self._lagged[:drop]

    def integrals(self, a_ns, b_ns):
        r"""
        Return :math:`\int_a^b x_3\,dt` and :math:`\int_a^b\!\int_a^s x_3\,dr\,ds` (exact).

        What the felt input adds to the rate and to the angle over [a, b] (times
        :math:`\beta`): the exact hold, segment by segment, of the lag.
        """
        i = self._segment(a_ns)
        starts, n, tau = self._starts, len(self._starts), self.tau
        once = twice = self.zero
        p = a_ns
        while p < b_ns:
            q = min(b_ns, starts[i + 1]) if i + 1 < n else b_ns
            width = (q - p) * 1e-9
            if i >= 0:
                u = self._commands[i]
                x_p = u if tau == 0.0 else each(_lagged, u, self._lagged[i],
                                                self._decay((p - starts[i]) * 1e-9))
                once, twice = each(_integrals, once, twice, u, x_p, width, tau,
                                   self._decay(width))
            else:  # before the first command: nothing felt, but the time counts
                twice = each(_integrals, once, twice, 0.0, 0.0, width, 0.0, 0.0)[1]
            p, i = q, i + 1
        return once, twice

    def mean(self, a_ns, b_ns):
        r"""
        Return the average felt input :math:`\frac{1}{b - a}\int_a^b x_3\,dt` over [a, b].

        An empty interval returns the felt input at ``a``.
        """
        if b_ns <= a_ns:
            return self.lagged(a_ns)
        i = self._segment(a_ns)
        if i == len(self._starts) - 1 and i >= 0 and self.tau == 0.0:  # one command throughout
            return self._commands[i]
        once = self.integrals(a_ns, b_ns)[0]
        return each(_times, once, 1.0 / ((b_ns - a_ns) * 1e-9))


def _times(value, factor):
    return value * factor
