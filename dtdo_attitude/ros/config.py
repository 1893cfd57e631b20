"""Default parameter values of each node, as the nodes declare them (no ROS import)."""

from ..parameters import CONTROLLER_PARAMETERS


def node_defaults():
    """Return ``{file stem: {parameter: default}}`` for the shipped config files."""
    from .controller_node import NODE_PARAMETERS
    from .defaults import ROS_DEFAULTS
    from .plant_node import PLANT_DEFAULTS, PLANT_PARAMETERS
    from .reference_node import REFERENCE_PARAMETERS

    def table(specs, overrides=None):
        overrides = overrides or {}
        return {s.name: overrides.get(s.name, s.default) for s in specs}

    return {'controller': table(CONTROLLER_PARAMETERS + NODE_PARAMETERS, ROS_DEFAULTS),
            'quad_plant_sim': table(PLANT_PARAMETERS, PLANT_DEFAULTS),
            'reference': table(REFERENCE_PARAMETERS)}
