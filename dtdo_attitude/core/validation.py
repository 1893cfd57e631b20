"""
Input checks used once, at the boundary of every public object.

Each helper returns a clean value (a tuple of floats or a float) or raises a
:mod:`dtdo_attitude.exceptions` error whose message names the value, e.g.
``zeta: expected 3 values in (-1, 1), got [0.2, 1.5, 0.2]``.
"""

import math
from numbers import Real

from .exceptions import ParameterError, ParameterTypeError, StateError


def _show(value):
    try:
        return '[' + ', '.join(repr(float(v)) for v in value) + ']'
    except (TypeError, ValueError):
        return repr(value)


def _as_floats(name, value, size, error=ParameterTypeError):
    if isinstance(value, (str, bytes)):
        raise error(f'{name}: expected {size} numbers, got {value!r}')
    if isinstance(value, Real):
        value = [value] * size
    try:
        items = list(value)
    except TypeError:
        raise error(f'{name}: expected {size} numbers, got {value!r}') from None
    if len(items) != size:
        raise error(f'{name}: expected {size} values, got {len(items)}: {_show(items)}')
    out = []
    for item in items:
        if isinstance(item, bool) or not isinstance(item, Real):
            try:
                item = float(item)  # numpy scalars
            except (TypeError, ValueError):
                raise error(f'{name}: expected {size} numbers, got {_show(items)}') from None
        out.append(float(item))
    return tuple(out)


def finite_vector(name, value, size=3):
    """Return ``value`` as a tuple of ``size`` finite floats or raise StateError."""
    out = _as_floats(name, value, size, StateError)
    if not all(math.isfinite(v) for v in out):
        raise StateError(f'{name}: expected {size} finite values, got {_show(out)}')
    return out


def vector_in(name, value, low, high, size=3, closed=False):
    """Return ``value`` as ``size`` floats in (low, high) (or [low, high])."""
    out = _as_floats(name, value, size)
    if closed:
        ok = all(low <= v <= high for v in out)
        span = f'[{low:g}, {high:g}]'
    else:
        ok = all(low < v < high for v in out)
        span = f'({low:g}, {high:g})'
    if not ok:
        raise ParameterError(f'{name}: expected {size} values in {span}, got {_show(out)}')
    return out


def positive_vector(name, value, size=3, allow_zero=False):
    """Return ``size`` finite floats that are > 0 (or >= 0 with allow_zero)."""
    out = _as_floats(name, value, size)
    ok = all(math.isfinite(v) and (v >= 0 if allow_zero else v > 0) for v in out)
    if not ok:
        what = 'non-negative' if allow_zero else 'positive'
        raise ParameterError(f'{name}: expected {size} finite {what} values, got {_show(out)}')
    return out


def _number(name, value):
    """Return ``value`` as a float (numpy scalars and numeric strings too) or raise."""
    if isinstance(value, bool) or not isinstance(value, Real):
        try:
            return float(value)
        except (TypeError, ValueError):
            raise ParameterTypeError(f'{name}: expected a number, got {value!r}') from None
    return float(value)


def positive(name, value, allow_zero=False):
    """Return ``value`` as a finite float > 0 (or >= 0)."""
    value = _number(name, value)
    if not math.isfinite(value) or value < 0 or (value == 0 and not allow_zero):
        what = 'non-negative' if allow_zero else 'positive'
        raise ParameterError(f'{name}: expected a finite {what} number, got {value!r}')
    return value


def finite(name, value):
    """Return ``value`` as a finite float."""
    value = _number(name, value)
    if not math.isfinite(value):
        raise ParameterError(f'{name}: expected a finite number, got {value!r}')
    return value


def choice(name, value, options):
    """Return ``value`` if it is one of ``options`` (strings)."""
    if value not in options:
        raise ParameterError(f'{name}: expected one of {", ".join(options)}, got {value!r}')
    return value
