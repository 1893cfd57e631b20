r"""
A known test signal added to the flown command, axis by axis, for identification.

:class:`Excitation` is a maximal-length pseudo-random binary sequence (PRBS,
9-bit LFSR :math:`x^9 + x^5 + 1`, 511 bits), each bit sent as a doublet
(Manchester code: :math:`+b` for ``bit_time`` :math:`T_b`, then :math:`-b`), of
amplitude :math:`A\, u_{\max,i}` on one axis at a time, ``duration`` seconds
each; then it ends by itself. Why this and not PX4 autotune's decaying square
wave or a chirp:

- for an amplitude bound a binary signal carries the most energy (crest
  factor 1), so the vehicle moves least for the information gained;
- the doublet gives each bit zero net impulse: no content at DC, where the
  vehicle would drift away from the reference (a plain PRBS's runs of 9 equal
  bits moved a crazyflie 0.1 rad at 0.2 of its limit), and its band, about
  :math:`0.1/T_b` to :math:`0.9/T_b` (10 to 90 Hz at 10 ms), covers motor lags of
  5-80 ms (corners 2-32 Hz) from their corner up and the phase of a delay of
  milliseconds; a square wave puts its energy at one frequency and its
  harmonics, a chirp at one frequency at a time, so a dropout loses a band;
- it is deterministic: the tick reproduces it in replay from the parameters.

The signal is a fraction of each axis' command limit; the loop adds it to the
law's command before the saturation, and the observer sees the sum as the
command flown (it is known input, not a disturbance).

References
----------
L. Ljung, *System Identification: Theory for the User*, 2nd ed., 1999, section 13.3
(PRBS: spectrum and crest factor).

"""

from dataclasses import dataclass

from .exceptions import ParameterError

_ORDER, _TAPS = 9, (9, 5)
AXES = ('roll', 'pitch', 'yaw')


def _prbs():
    """Return the 511 values (+-1.0) of the maximal-length 9-bit LFSR sequence."""
    state, out = 0x1FF, []
    for _ in range((1 << _ORDER) - 1):
        bit = ((state >> (_TAPS[0] - 1)) ^ (state >> (_TAPS[1] - 1))) & 1
        out.append(1.0 if state & 1 else -1.0)
        state = ((state << 1) | bit) & 0x1FF
    return tuple(out)


PRBS = _prbs()


@dataclass(frozen=True)
class ExcitationSpec:
    """
    The ``sysid.*`` parameters.

    Attributes
    ----------
    amplitude : float
        Fraction of each axis' command limit, in [0, 0.5]; 0 = off.
    duration : float
        Seconds per axis.
    axes : tuple of bool
        Roll, pitch, yaw: which are excited (in that order).
    bit_time : float
        Seconds per half of a bit's doublet; 0 = :func:`auto_bit_time` of the model.
    abort_error : float
        The excitation ends early when a tracking error exceeds this (rad).
    start_delay : float
        Seconds of flight (from the first flying tick after it is set) before it starts.

    """

    amplitude: float = 0.0
    duration: float = 10.0
    axes: tuple = (True, True, True)
    bit_time: float = 0.0
    abort_error: float = 0.2
    start_delay: float = 2.0

    def __post_init__(self):
        if not 0.0 <= self.amplitude <= 0.5:
            raise ParameterError(f'sysid.amplitude: expected a fraction of the command limit '
                                 f'in [0, 0.5], got {self.amplitude!r}')
        if not self.duration > 0.0 or not self.bit_time >= 0.0:
            raise ParameterError(f'sysid.duration > 0, sysid.bit_time >= 0 s expected, got '
                                 f'{self.duration!r}, {self.bit_time!r}')

    @classmethod
    def from_values(cls, values):
        """Build from the node's ``sysid.*`` values."""
        return cls(float(values['sysid.amplitude']), float(values['sysid.duration']),
                   tuple(bool(v) for v in values['sysid.axes']),
                   float(values['sysid.bit_time']), float(values['sysid.abort_error']),
                   float(values['sysid.start_delay']))

    @property
    def enabled(self):
        """Return True when there is something to excite."""
        return self.amplitude > 0.0 and any(self.axes)


MAX_AUTO_BIT = 0.04  # s: longer bits move a light vehicle too far (a crazyflie 0.06 rad)


def auto_bit_time(model):
    """
    Return the bit time for ``sysid.bit_time`` 0: the motor time constant in [T0, 40 ms].

    Bits much shorter than the motor lag leave only the product of inertia and lag
    visible (the rotors never settle within a bit): over DDS, 20 ms bits on a 40 ms
    motor put the inertia 14% off, 40 ms bits 3% (``docs/identify.md``).
    """
    return min(max(model.sample_period, model.motor_time_constant), MAX_AUTO_BIT)


_AXES = ('roll', 'pitch', 'yaw')


def refusal(spec, limit):
    """
    Return why ``spec`` cannot excite a vehicle with command limits ``limit``, or None.

    The amplitude is a fraction of each axis' command limit; a limit of 0 (none, the
    ``gains: manual`` default) would make a silent excitation of zero.
    """
    if not spec.enabled:
        return None
    unlimited = [_AXES[i] for i in range(3) if spec.axes[i] and not float(limit[i]) > 0.0]
    if not unlimited:
        return None
    return (f'sysid.amplitude {spec.amplitude:g}: a fraction of command_limit, which is 0 '
            f'(no limit) on {", ".join(unlimited)}; set command_limit, or gains: auto (it '
            'designs one), or leave those axes out of sysid.axes')


class Excitation:
    """
    The schedule of one excitation: armed, running axis by axis, then done.

    Parameters
    ----------
    spec : ExcitationSpec
    limit : sequence of 3 float
        Each axis' command limit (control units): the amplitude's unit.
    bit_time : float, optional
        Used where ``spec.bit_time`` is 0 (the loop gives :func:`auto_bit_time`).

    Attributes
    ----------
    state : str
        ``armed`` (waiting for the first flying tick), ``running``, ``done``,
        ``aborted``, or ``refused`` (:func:`refusal`: nothing is added).
    reason : str or None
        Why it was aborted or refused.

    """

    def __init__(self, spec, limit, bit_time=0.01):
        self.spec, self.limit = spec, tuple(float(v) for v in limit)
        self.bit_time = spec.bit_time or float(bit_time)
        self.axes = [i for i in range(3) if spec.axes[i]] if spec.enabled else []
        self.state = 'armed' if self.axes else 'done'
        self.start_ns, self.reason = None, refusal(spec, self.limit)
        if self.reason is not None:
            self.axes, self.state = [], 'refused'

    @property
    def active(self):
        """Return True while the signal may still be added."""
        return self.state in ('armed', 'running')

    def axis_at(self, t_ns):
        """Return the axis excited at ``t_ns`` (0-2), or None outside the schedule."""
        if self.start_ns is None:
            return None
        k = int((int(t_ns) - self.start_ns) // int(round(self.spec.duration * 1e9)))
        return self.axes[k] if 0 <= k < len(self.axes) else None

    def sample(self, t_ns):
        """
        Return the signal (control units, 3 values) for the tick at ``t_ns``, or None.

        The first call starts the clock (``start_delay`` before the first bit); None
        before and once it is over.
        """
        if not self.active:
            return None
        if self.start_ns is None:
            self.start_ns = int(t_ns) + int(round(self.spec.start_delay * 1e9))
        if int(t_ns) < self.start_ns:
            return None
        self.state = 'running'
        axis = self.axis_at(t_ns)
        if axis is None:
            self.state = 'done'
            return None
        into = (int(t_ns) - self.start_ns) % int(round(self.spec.duration * 1e9))
        half = int(into // int(round(self.bit_time * 1e9)))
        bit = PRBS[(half // 2) % len(PRBS)] * (1.0 if half % 2 == 0 else -1.0)
        out = [0.0, 0.0, 0.0]
        out[axis] = bit * self.spec.amplitude * self.limit[axis]
        return tuple(out)

    def check(self, tracking_error):
        """End the excitation when a tracking error passes ``abort_error``; say if it did."""
        worst = max(abs(e) for e in tracking_error)
        if self.state == 'running' and worst > self.spec.abort_error:
            self.abort(f'tracking error {worst:.3f} rad > sysid.abort_error '
                       f'{self.spec.abort_error:g} rad')
            return True
        return False

    def abort(self, reason):
        """End a running excitation now, with ``reason`` (an armed one waits on)."""
        if self.state == 'running':
            self.state, self.reason = 'aborted', reason


__all__ = ['AXES', 'Excitation', 'ExcitationSpec', 'PRBS', 'auto_bit_time']
