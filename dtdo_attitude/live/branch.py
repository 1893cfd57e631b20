r"""
Which of the two Euler solutions the vehicle is on, after a gap: asked of the dynamics.

A unit quaternion has two ZYX solutions,

.. math::

    (\phi, \theta, \psi) \quad\text{and}\quad (\phi + \pi,\ \pi - \theta,\ \psi + \pi),

with Euler rates :math:`(\dot\phi, \dot\theta, \dot\psi)` and
:math:`(\dot\phi, -\dot\theta, \dot\psi)`. While the Imu streams, continuity
picks one (:func:`~dtdo_attitude.core.euler.euler_nearest` nearest the last
rates). Across a gap the loop takes the one nearest the model's prediction, and
that can be wrong: after a second of zero torque under the paper's fault the
prediction was 1.5 rad off in pitch and 4 rad in yaw, and the vehicle near pitch
:math:`3\pi/2`, where the two solutions are 0.2 rad apart in pitch. On a plant
whose states are Euler angles (the paper's), the two are different states, and
on the wrong one the pitch command acts with the wrong sign: the law doubled it
every tick and lost the vehicle.

The measurement cannot tell them apart; the model can. Over each interval
between measurements, :func:`~dtdo_attitude.core.observer.propagate` predicts
the rates from the previous measurement with the commands flown and no
disturbance, on each solution:

.. math::

    r_h = \lVert X_{2,h}(k) - \hat X_{2,h}(k \mid k-1) \rVert^2, \quad h \in \{a, b\}.

The right solution leaves the disturbance (:math:`T_0 d`); the wrong one also
leaves twice the coupling's and the command's share of the pitch acceleration.
The two solutions are at least :math:`\pi\sqrt 2` rad apart (roll and yaw
differ by :math:`\pi`), so a prediction within :data:`MISSED` rad of the chosen
one leaves no doubt. The check runs only when the prediction missed it by more
(the vehicle moved while nobody measured it), and it switches only on a
decisive misfit (:data:`DECISIVE` over at least :data:`MIN_INTERVALS`
intervals); it ends after :data:`MAX_INTERVALS`. An interval whose rates were
clipped to ``max_rate`` measures the limit and is not scored.

References
----------
The paper's model, eq. (3)-(4): its states :math:`x_1 \ldots x_6` are the Euler
angles and their rates.

"""

import math
from dataclasses import replace

from ..core.euler import wrapped
from ..core.observer import propagate

MISSED = 0.5         # rad: a prediction further from the chosen solution leaves it open
DECISIVE = 25.0      # the misfit ratio (squared rates) that switches
MIN_INTERVALS = 2
MAX_INTERVALS = 8


def other_solution(attitude, rates):
    """Return the other ZYX solution of the same rotation and its Euler rates."""
    r, p, y = attitude
    return (r + math.pi, math.pi - p, y + math.pi), (rates[0], -rates[1], rates[2])


def _distance(a, b):
    """Return the Euclidean distance (rad) of Euler triples, each angle the whole turns nearest."""
    return math.sqrt(sum(float(wrapped(x - t)) ** 2 for x, t in zip(a, b)))


class BranchCheck:
    """
    After a gap, test the chosen Euler solution against the other one by the model's fit.

    Attributes
    ----------
    active : bool
        A check runs.
    switches, checks : int
        Solutions changed, and checks armed, since construction.

    """

    def __init__(self):
        self.active = False
        self.switches = self.checks = 0
        self._prev = None
        self._misfit = [0.0, 0.0]
        self._intervals = 0

    def arm(self, measurement, prediction, clipped=False):
        """
        Start a check on ``measurement`` if the ``prediction`` (rad) missed it.

        ``clipped``: its rates were clipped to ``max_rate`` (the first interval is
        then not scored). Returns whether a check runs.
        """
        self.active = False
        if prediction is None:
            return False
        if _distance(measurement.attitude, prediction) <= MISSED:
            return False
        self.active, self.checks = True, self.checks + 1
        self._prev, self._misfit, self._intervals = (measurement, clipped), [0.0, 0.0], 0
        return True

    def update(self, measurement, clipped, controller):
        """
        Score the interval ending at ``measurement``; return True if the other solution won.

        ``clipped``: its rates were clipped to ``max_rate``. ``controller``: the
        :class:`~dtdo_attitude.core.controller.DtdoController` flying (its model,
        the commands it flew, its observer's discretization). The caller then
        re-extracts the measurement on :func:`other_solution` and starts the DTDO
        afresh; the check has ended.
        """
        if not self.active:
            return False
        (prev, prev_clipped), self._prev = self._prev, (measurement, clipped)
        if prev_clipped or clipped or measurement.stamp_ns <= prev.stamp_ns:
            return False
        for h, (m0, m1) in enumerate(((prev, measurement),
                                      (_other(prev), _other(measurement)))):
            _, x2 = propagate(controller.model, m0.attitude, m0.rates, m0.stamp_ns,
                              m1.stamp_ns, controller.timeline, zoh=controller.observer.zoh)
            self._misfit[h] += sum((a - b) ** 2 for a, b in zip(m1.rates, x2))
        self._intervals += 1
        chosen, other = self._misfit
        if self._intervals >= MIN_INTERVALS and chosen > DECISIVE * other:
            self.active, self.switches = False, self.switches + 1
            return True
        if self._intervals >= MAX_INTERVALS:
            self.active = False
        return False


def _other(m):
    """Return the :class:`~.loop.Measurement` ``m`` on the other solution."""
    attitude, rates = other_solution(m.attitude, m.rates)
    return replace(m, attitude=attitude, rates=rates)
