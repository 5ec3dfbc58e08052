"""forcekit: force control of robots that measure position but not velocity.

Model a flexible joint and its contact, design impedance, compliance and direct
force control, and simulate the sampled-data loop -- reproducing Henriksson,
*Observer-based Impedance Control in Robotics*, Lund 2000.
"""

from ._core.errors import (
    DescriptionError,
    DivergenceError,
    ForcekitError,
    ModelConsistencyWarning,
    ModelConversionWarning,
    NotFittedError,
    ParameterError,
    SamplingError,
    ScenarioError,
)

__version__ = "0.1.0"

__all__ = [
    "ForcekitError",
    "ParameterError",
    "SamplingError",
    "ScenarioError",
    "DivergenceError",
    "DescriptionError",
    "ModelConsistencyWarning",
    "ModelConversionWarning",
    "NotFittedError",
    "__version__",
]
