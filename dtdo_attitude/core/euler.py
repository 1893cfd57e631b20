r"""
ZYX (yaw-pitch-roll) quaternions and a continuous Euler-angle extraction.

:math:`q = q_z(\psi)\,q_y(\theta)\,q_x(\phi)`. A quaternion has two ZYX
solutions, :math:`(\phi, \theta, \psi)` and
:math:`(\phi + \pi, \pi - \theta, \psi + \pi)`, each defined up to
:math:`2\pi`; :func:`euler_nearest` returns the one nearest a prediction, so
a pitch that passes :math:`\pm\pi/2` (the paper's reference reaches 2.0 rad)
stays continuous. At the singularity itself only :math:`\phi \mp \psi` is
defined; the split keeps the prediction's.
"""

import math

import numpy as np

_TWO_PI = 2.0 * math.pi


def quaternion_from_euler(roll, pitch, yaw):
    """Return ``(x, y, z, w)`` of the ZYX rotation (rad)."""
    cr, sr = math.cos(0.5 * roll), math.sin(0.5 * roll)
    cp, sp = math.cos(0.5 * pitch), math.sin(0.5 * pitch)
    cy, sy = math.cos(0.5 * yaw), math.sin(0.5 * yaw)
    return (sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy,
            cr * cp * cy + sr * sp * sy)


def wrapped(error):
    r"""
    Return angle differences taken to :math:`[-\pi, \pi]`: a whole turn is the same attitude.

    Floats or numpy arrays (elementwise), :math:`e - 2\pi\,\mathrm{round}(e / 2\pi)`.
    """
    return error - _TWO_PI * np.round(error / _TWO_PI)


def _wrap_near(angle, target):
    return angle + _TWO_PI * round((target - angle) / _TWO_PI)


def euler_nearest(q, prediction=(0.0, 0.0, 0.0)):
    """
    Return the ZYX Euler angles of unit quaternion ``q = (x, y, z, w)`` nearest ``prediction``.

    The caller normalizes ``q``. Both ZYX solutions and their 2π wraps are
    considered; the one with the smallest squared distance wins.
    """
    x, y, z, w = q
    pr, pp, py = prediction
    s = 2.0 * (w * y - z * x)
    s = 1.0 if s > 1.0 else (-1.0 if s < -1.0 else s)
    pitch = math.asin(s)
    if 1.0 - abs(s) < 1e-12:
        # Gimbal lock: only roll - yaw (pitch = +pi/2) or roll + yaw (-pi/2) is defined.
        sign = 1.0 if s > 0 else -1.0
        combo = 2.0 * math.atan2(x, w)
        target = pr - sign * py
        combo = _wrap_near(combo, target)
        delta = combo - target
        pitch = _wrap_near(pitch, pp)
        return (pr + 0.5 * delta, pitch, py - sign * 0.5 * delta)
    roll = math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    yaw = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    best, best_d = None, math.inf
    for r, p, yw in ((roll, pitch, yaw), (roll + math.pi, math.pi - pitch, yaw + math.pi)):
        cand = (_wrap_near(r, pr), _wrap_near(p, pp), _wrap_near(yw, py))
        d = (cand[0] - pr) ** 2 + (cand[1] - pp) ** 2 + (cand[2] - py) ** 2
        if d < best_d:
            best, best_d = cand, d
    return best


# Below this |cos(pitch)| the Euler rates are taken at this value: the ZYX rates are
# singular at pitch = +-pi/2, where only roll -+ yaw rate is defined.
COS_PITCH_FLOOR = 1e-6


def body_to_euler_rates(attitude, body_rates):
    r"""
    Return the ZYX Euler-angle rates of body rates :math:`\omega` (FLU) at ``attitude``.

    .. math::

        \dot\phi = p + (q\sin\phi + r\cos\phi)\tan\theta, \quad
        \dot\theta = q\cos\phi - r\sin\phi, \quad
        \dot\psi = (q\sin\phi + r\cos\phi)/\cos\theta

    Near pitch :math:`\pm\pi/2` the map is singular: :math:`\cos\theta` is
    floored at :data:`COS_PITCH_FLOOR` (with its sign), so the rates stay
    finite; a body-rate error e there becomes an Euler-rate error of about
    :math:`e/|\cos\theta|`.
    """
    roll, pitch = attitude[0], attitude[1]
    p, q, r = body_rates
    sr, cr = math.sin(roll), math.cos(roll)
    cp, sp = math.cos(pitch), math.sin(pitch)
    if abs(cp) < COS_PITCH_FLOOR:
        cp = math.copysign(COS_PITCH_FLOOR, cp)
    w = (q * sr + r * cr) / cp
    return (p + w * sp, q * cr - r * sr, w)


def euler_rates_to_body(attitude, euler_rates):
    r"""
    Return the body rates (FLU) of ZYX Euler-angle rates at ``attitude`` (the inverse map).

    .. math::

        p = \dot\phi - \dot\psi\sin\theta, \quad
        q = \dot\theta\cos\phi + \dot\psi\sin\phi\cos\theta, \quad
        r = -\dot\theta\sin\phi + \dot\psi\cos\phi\cos\theta
    """
    roll, pitch = attitude[0], attitude[1]
    dr, dp, dy = euler_rates
    sr, cr = math.sin(roll), math.cos(roll)
    cp, sp = math.cos(pitch), math.sin(pitch)
    return (dr - dy * sp, dp * cr + dy * sr * cp, -dp * sr + dy * cr * cp)
