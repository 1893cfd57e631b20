"""
The parameter table (:mod:`dtdo_attitude.core.parameters`) as files and ``--set`` use it.

Flattening nested YAML to dotted names, parsing ``name=value`` overrides, and
resolving a set of values against the table (unknown names are refused with
the known ones listed).
"""

from ..core.exceptions import ScenarioError
from ..core.parameters import (CONTROLLER_NODE_PARAMETERS, CONTROLLER_PARAMETERS,  # noqa: F401
                               FAULT_TYPES, PLANTS, REFERENCE_TYPES, SCENARIO_PARAMETERS,
                               ParamSpec)

ALL_PARAMETERS = {p.name: p for p in CONTROLLER_PARAMETERS + SCENARIO_PARAMETERS}


def flatten(tree, prefix=''):
    """Flatten nested mappings to dotted names (``{'fault': {'type': x}}`` -> ``fault.type``)."""
    out = {}
    for key, value in tree.items():
        name = f'{prefix}{key}'
        if isinstance(value, dict):
            out.update(flatten(value, name + '.'))
        else:
            out[name] = value
    return out


def parse_overrides(items):
    """Parse ``name=value`` strings (YAML values) into a dict, rejecting bad syntax."""
    import yaml

    out = {}
    for item in items or ():
        if '=' not in item:
            raise ScenarioError(f'--set: expected name=value, got {item!r}')
        name, text = item.split('=', 1)
        name = name.strip()
        try:
            value = yaml.safe_load(text) if text.strip() else text
        except yaml.YAMLError:
            value = text
        out[name] = value
    return out


def resolve(values, table=ALL_PARAMETERS):
    """Return defaults updated with ``values``, every key known and coerced."""
    unknown = sorted(set(values) - set(table))
    if unknown:
        raise ScenarioError(f'unknown parameter {unknown[0]!r} (known: '
                            f'{", ".join(sorted(table))})')
    out = {name: spec.default for name, spec in table.items()}
    for name, value in values.items():
        out[name] = table[name].coerce(value)
    return out
