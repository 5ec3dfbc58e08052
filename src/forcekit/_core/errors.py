"""The exception tree of forcekit.

Every error raised on purpose derives from :class:`ForcekitError`; each subclass
also inherits the built-in type a caller would naturally catch, so
``except ValueError`` keeps working.  Messages name the offending field, its
value and what was expected.
"""

from __future__ import annotations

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
]


class ForcekitError(Exception):
    """Root of every error forcekit raises on purpose."""


class ParameterError(ForcekitError, ValueError):
    """A parameter is out of its domain (negative mass, NaN stiffness, ...)."""


class SamplingError(ParameterError):
    """Sample periods do not fit together (Ts <= 0, Ts not a multiple of the step)."""


class ScenarioError(ForcekitError, ValueError):
    """A scenario is unknown or its file is malformed."""


class DivergenceError(ForcekitError, RuntimeError):
    """The simulated state left every sensible bound: the closed loop is unstable.

    Attributes
    ----------
    time : float
        Simulation time (s) at which the divergence was detected.
    """

    def __init__(self, message: str, time: float = float("nan")) -> None:
        super().__init__(message)
        self.time = time


class DescriptionError(ForcekitError, ValueError):
    """A robot description (MJCF or URDF) that does not parse or does not compile.

    Attributes
    ----------
    path : str or None
        The file (None for a description given as text).
    line : int or None
        The line the parser named, when it named one.
    """

    def __init__(self, message: str, path: str | None = None, line: int | None = None) -> None:
        super().__init__(message)
        self.path = path
        self.line = line


class NotFittedError(ForcekitError, ValueError, AttributeError):
    """An estimator was used before ``.fit(data)``."""


class ModelConsistencyWarning(UserWarning):
    """A grey-box parameter set does not correspond to one physical two-mass model."""


class ModelConversionWarning(UserWarning):
    """A model file held another structure, converted to a two-mass joint by a fit.

    Attributes
    ----------
    fit : object
        The :class:`forcekit.models.TwoMassFit` (model and residual), or None.
    """

    def __init__(self, message: str, fit: object = None) -> None:
        super().__init__(message)
        self.fit = fit
