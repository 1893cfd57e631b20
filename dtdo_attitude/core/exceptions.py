"""
The package's error types.

Every error raised for bad input derives from :class:`ValueError` or
:class:`TypeError`, so callers that already catch those keep working, and the
CLI and the ROS nodes turn them into one line naming the offending value.
"""


class DtdoError(Exception):
    """Base class of every error this package raises on purpose."""


class ParameterError(DtdoError, ValueError):
    """A parameter (gain, model constant, option) is outside its valid range."""


class ParameterTypeError(DtdoError, TypeError):
    """A parameter has the wrong type or shape."""


class StateError(DtdoError, ValueError):
    """A state, measurement or command is not finite or has the wrong shape."""


class ScenarioError(DtdoError, ValueError):
    """A scenario file or ``--set`` override names an unknown key or bad value."""


class DivergenceError(DtdoError, ArithmeticError):
    """A closed loop left its bounded region (the caller asked to raise)."""


class BagError(DtdoError, ValueError):
    """A bag file cannot be read or lacks what an analysis needs."""


class IdentificationError(DtdoError, ValueError):
    """A flight cannot identify what was asked (too little excitation, too few samples)."""
