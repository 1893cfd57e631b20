"""
One kernel per concept, for one vehicle and for many runs.

The law, the observer and the actuator model are written once, as functions of
one axis' numbers (:func:`~dtdo_attitude.core.controller.law`,
:func:`~dtdo_attitude.core.observer.propagate` ...). :func:`each` runs such a
kernel on a vehicle's 3-tuples of floats, axis by axis (plain float arithmetic:
numpy costs several microseconds per operation on 3-vectors, and the node's
tick does a few hundred of them), or once on arrays of runs x 3 (the batch
engine), so the same lines serve both.
"""


def each(kernel, *args):
    """
    Apply the per-axis ``kernel`` to ``args``; return what it returns, per axis.

    With a 3-tuple as the first argument every tuple argument is taken axis by
    axis and every other one (a float) as it is, and the result is a 3-tuple
    (or a tuple of 3-tuples, one per output, if the kernel returns several).
    Otherwise the arguments are arrays that broadcast, and the kernel runs once.
    """
    if type(args[0]) is not tuple:
        return kernel(*args)
    out = [kernel(*axis) for axis in zip(*[a if type(a) is tuple else (a, a, a) for a in args])]
    if type(out[0]) is tuple:
        return tuple(zip(*out))
    return tuple(out)


def clip(value, limit):
    """Return ``value`` clipped to ``[-limit, limit]`` per axis where ``limit`` > 0."""
    if type(value) is tuple:
        return tuple(min(max(v, -lim), lim) if lim > 0.0 else v for v, lim in zip(value, limit))
    import numpy as np

    lim = np.asarray(limit, dtype=float)
    return np.where(lim > 0.0, np.clip(value, -lim, lim), value)


def zeros_like(value):
    """Return zeros of the shape of ``value`` (a 3-tuple or an array)."""
    if type(value) is tuple:
        return (0.0, 0.0, 0.0)
    return value * 0.0
