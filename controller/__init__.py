"""Controllers of the electropneumatic bench (docs/model.md §4): the paper's sliding-mode law and its kin.

The master builds one with :func:`make_controller` from a scenario's ``controller`` and
``sensing`` mappings and calls its ``reset()`` then ``step(t, measured, reference)`` every sample
(:mod:`controller.base`). See ``docs/controllers.md``.
"""

from .base import Controller, ControlOutput, Measurement, Reference
from .factory import (
    BUILTIN_TYPES,
    CONTROLLER_DEFAULTS,
    DEFAULTS,
    EPS_DEFAULTS,
    SENSING_DEFAULTS,
    load_user_class,
    make_controller,
    make_sensing,
)
from .laws import (
    Continuous,
    ExponentPolicy,
    Linear,
    Switching,
    Twisting,
    homogeneous_omega,
    sign,
    signed_power,
)
from .nominal import NOMINAL_OVERRIDES, NominalModel, nominal_model, nominal_parameters
from .pid import PositionPID
from .sensing import LevantDifferentiator, Sensing, StateVariableFilter
from .sliding import SlidingModeController
from .theorem import (
    REQUIRED_TRACE_KEYS,
    BoundsEstimate,
    BoundStats,
    TheoremCheck,
    check_conditions,
    estimate_bounds,
    omega_of,
)

__all__ = [
    "BUILTIN_TYPES",
    "CONTROLLER_DEFAULTS",
    "DEFAULTS",
    "EPS_DEFAULTS",
    "NOMINAL_OVERRIDES",
    "REQUIRED_TRACE_KEYS",
    "SENSING_DEFAULTS",
    "BoundStats",
    "BoundsEstimate",
    "Continuous",
    "ControlOutput",
    "Controller",
    "ExponentPolicy",
    "LevantDifferentiator",
    "Linear",
    "Measurement",
    "NominalModel",
    "PositionPID",
    "Reference",
    "Sensing",
    "SlidingModeController",
    "StateVariableFilter",
    "Switching",
    "TheoremCheck",
    "Twisting",
    "check_conditions",
    "estimate_bounds",
    "homogeneous_omega",
    "load_user_class",
    "make_controller",
    "make_sensing",
    "nominal_model",
    "nominal_parameters",
    "omega_of",
    "sign",
    "signed_power",
]
