"""Declare the core's parameter table as ROS parameters with descriptors."""

from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                ParameterType)

_TYPES = {'float': ParameterType.PARAMETER_DOUBLE, 'int': ParameterType.PARAMETER_INTEGER,
          'bool': ParameterType.PARAMETER_BOOL, 'str': ParameterType.PARAMETER_STRING,
          'float[]': ParameterType.PARAMETER_DOUBLE_ARRAY,
          'bool[]': ParameterType.PARAMETER_BOOL_ARRAY}


def _ros_value(spec, value):
    if spec.size:
        base = spec.kind.split('[')[0]
        return [float(v) if base == 'float' else bool(v) for v in value]
    return value


def descriptor(spec, read_only=False):
    """Return the ParameterDescriptor of a :class:`ParamSpec`."""
    base = spec.kind.split('[')[0]
    kind = base + '[]' if spec.size else base
    d = ParameterDescriptor(name=spec.name, type=_TYPES[kind], description=spec.description,
                            read_only=read_only)
    notes = []
    if spec.choices:
        notes.append('one of: ' + ', '.join(spec.choices))
    if spec.size:
        notes.append(f'{spec.size} values (roll, pitch, yaw)' if spec.size == 3
                     else f'{spec.size} values')
    if spec.low is not None and spec.high is not None:
        span = f'({spec.low:g}, {spec.high:g})' if spec.open_range else \
            f'[{spec.low:g}, {spec.high:g}]'
        notes.append('each in ' + span if spec.size else 'in ' + span)
        if not spec.size and not spec.open_range:
            if base == 'float':
                d.floating_point_range = [FloatingPointRange(
                    from_value=float(spec.low), to_value=float(spec.high), step=0.0)]
            elif base == 'int':
                d.integer_range = [IntegerRange(from_value=int(spec.low),
                                                to_value=int(spec.high), step=1)]
    d.additional_constraints = '; '.join(notes)
    return d


def declare(node, specs, defaults=None, read_only=()):
    """
    Declare ``specs`` on ``node`` (defaults overridable); return their values.

    A value from the command line or a parameters file is taken as the table
    takes it, before rclpy types it: an integer where a double is declared is
    that number (``-p model.ixx:=1``), one value where a per-axis array is
    declared sets every axis (``-p a1:=-0.7``). Anything else raises the
    table's ParameterError, naming the parameter, the value and what was
    expected (the node's ``main`` prints it as one line and exits 2).
    """
    defaults = defaults or {}
    overrides = getattr(node, '_parameter_overrides', {})  # rclpy's: command line and files
    for spec in specs:
        value = defaults.get(spec.name, spec.default)
        given = overrides.get(spec.name)
        if given is not None and given.value is not None:
            value = spec.coerce(tuple(given.value) if isinstance(given.value, (list, tuple))
                                else given.value)
        node.declare_parameter(spec.name, _ros_value(spec, value),
                               descriptor(spec, spec.name in read_only), ignore_override=True)
    return read(node, specs)


def read(node, specs):
    """Return ``{name: value}`` with arrays as tuples, coerced by the table."""
    out = {}
    for spec in specs:
        value = node.get_parameter(spec.name).value
        out[spec.name] = spec.coerce(tuple(value) if spec.size else value)
    return out


def changes_of(params, specs):
    """Return ``{name: value}`` of the rclpy ``params`` that belong to ``specs``."""
    names = {s.name: s for s in specs}
    out = {}
    for p in params:
        if p.name in names:
            v = p.value
            out[p.name] = tuple(v) if names[p.name].size and v is not None else v
    return out
