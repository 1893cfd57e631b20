r"""
A gain trial: fly new gains for a test window, and fly the old ones back if they do badly.

PX4's multicopter autotune applies its gains in flight with ``MC_AT_APPLY`` 2 and
keeps them unless the vehicle oscillates; nothing there checks a bound on the
tracking. Here the bound is explicit: during the window, the first tick whose
tracking error exceeds ``bound`` on any axis, or on which recovery flies the
vehicle, reverts to the gains flown before the trial. A window that passes keeps
the new ones:

.. math::

    \text{revert at the first } t \in [t_0, t_0 + W] \text{ with }
    \max_i |e_i(t)| > b \text{ or recovery engaged; else keep at } t_0 + W.

The trial is ROS-free: :class:`~dtdo_attitude.live.control_loop.ControlLoop`
judges it once per tick, the node only starts it (``dtdo_controller/apply_tuned``).
"""

from dataclasses import dataclass

from .exceptions import ParameterError


@dataclass
class GainTrial:
    """
    One trial of new gains.

    Attributes
    ----------
    window : float
        Seconds the new gains must hold for.
    bound : float
        Largest tracking error (rad) on any axis during the window.
    previous : tuple
        ``(model, gains)`` flown before the trial: what a revert flies.
    source : str
        Where the new gains came from (a file's path), for the messages.
    state : str
        ``testing``, then ``kept`` or ``reverted``.
    reason : str
        Why it ended ('' while testing).
    start_ns : int or None
        The first tick judged (ROS clock, ns).
    worst : float
        The largest tracking error seen (rad).

    """

    window: float
    bound: float
    previous: tuple
    source: str = ''
    state: str = 'testing'
    reason: str = ''
    start_ns: int = None
    worst: float = 0.0

    def __post_init__(self):
        if not self.window > 0.0:
            raise ParameterError(f'tune.test_window: expected seconds > 0, got {self.window!r}')
        if not self.bound > 0.0:
            raise ParameterError(f'tune.revert_error: expected rad > 0, got {self.bound!r}')

    def judge(self, now_ns, tracking_error, recovering=False):
        """
        Judge one tick; return True when the trial ended with a revert on it.

        Parameters
        ----------
        now_ns : int
            The tick's instant (ns).
        tracking_error : sequence of 3 float
            The controller's tracking error at the tick (rad).
        recovering : bool
            Whether recovery flew this tick.

        """
        if self.state != 'testing':
            return False
        if self.start_ns is None:
            self.start_ns = now_ns
        worst = max(abs(float(e)) for e in tracking_error)
        self.worst = max(self.worst, worst)
        if recovering or worst > self.bound:
            self.state = 'reverted'
            self.reason = ('recovery engaged' if recovering else
                           f'tracking error {worst:.4f} rad > tune.revert_error {self.bound:g}')
            self.reason += f' after {(now_ns - self.start_ns) * 1e-9:.2f} s'
            return True
        if (now_ns - self.start_ns) * 1e-9 >= self.window:
            self.state = 'kept'
            self.reason = (f'held {self.window:g} s, worst tracking error {self.worst:.4f} rad '
                           f'<= {self.bound:g}')
        return False


__all__ = ['GainTrial']
