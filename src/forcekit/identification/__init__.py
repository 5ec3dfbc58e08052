"""System identification: data sets, excitation signals, black-box and grey-box models.

Every estimator (:class:`ARX`, :class:`ARMAX`, :class:`TwoMassPEM`,
:class:`RigidJointIDIM`) is an :class:`Estimator`, scikit-learn's estimator
contract: the constructor stores the settings under their own names
(``get_params``/``set_params``; :func:`sklearn.base.clone` works on them),
``fit(data)`` returns the estimator with the learned attributes ending in
``_``, a fitted-only method called before the fit raises
:class:`NotFittedError`, and ``score(data)`` is the estimator's fit measure
on a data set (larger is better; see each class).

References
----------
D. Henriksson, *Observer-based Impedance Control in Robotics*, MSc thesis,
Lund Institute of Technology, 2000, chapter 4 and Appendix B.
"""

from ._data import IODataset
from ._data_prep import appendix_b1_split
from ._excitation import (
    Excitation,
    Samples,
    chirp,
    multisine,
    open_loop_response,
    prbs,
    ramp,
    sinusoid,
    step,
    thesis_prbs,
)

__all__ = [
    "IODataset",
    "appendix_b1_split",
    "Excitation",
    "Samples",
    "prbs",
    "thesis_prbs",
    "step",
    "ramp",
    "sinusoid",
    "chirp",
    "multisine",
    "open_loop_response",
]

# black-box polynomial models and validation tools
from ._armax import ARMAX  # noqa: E402
from ._arx import (  # noqa: E402
    ARX,
    NotFittedError,
    fit_percent_value,
    load_polynomial_model,
    save_polynomial_model,
)
from ._base import Estimator  # noqa: E402
from ._validation import (  # noqa: E402
    Coherence,
    Comparison,
    FrequencyResponse,
    PoleZeroMap,
    ResidualAnalysis,
    coherence,
    compare,
    fit_percent,
    model_frequency_response,
    plot_bode,
    plot_coherence,
    plot_comparison,
    plot_pole_zero,
    plot_residuals,
    pole_zero_map,
    residual_analysis,
    spectral_estimate,
)

__all__ += [
    "Estimator", "ARX", "ARMAX", "NotFittedError", "save_polynomial_model", "load_polynomial_model",
    "residual_analysis", "ResidualAnalysis", "coherence", "Coherence", "spectral_estimate",
    "model_frequency_response", "FrequencyResponse", "pole_zero_map", "PoleZeroMap",
    "compare", "Comparison", "fit_percent", "fit_percent_value",
    "plot_residuals", "plot_coherence", "plot_bode", "plot_pole_zero", "plot_comparison",
]

# grey-box continuous-time PEM, identifiability, initial values, IDIM-LS
from ._greybox import TwoMassPEM, sample_two_mass, simulate_two_mass  # noqa: E402
from ._identifiability import (  # noqa: E402
    IdentifiabilityResult,
    physical_parameterisation,
    structural_identifiability,
    theta_parameterisation,
    transfer_coefficients,
    two_mass_identifiability,
)
from ._idim import (  # noqa: E402
    ClosedLoopSimulation,
    EMPSRecord,
    RigidJointIDIM,
    RigidJointModel,
    load_emps,
    simulate_emps,
    simulate_rigid_closed_loop,
)
from ._initial import (  # noqa: E402
    FrequencyResponseEstimate,
    ResonanceEstimate,
    StepResponseEstimate,
    coefficient_equations_residual,
    estimate_frequency_response,
    initial_model,
    low_frequency_parameters,
    resonance_parameters,
    solve_coefficient_equations,
    step_response_parameters,
    transfer_parameters_from_experiments,
)

__all__ += [
    "TwoMassPEM", "sample_two_mass", "simulate_two_mass",
    "structural_identifiability", "two_mass_identifiability", "IdentifiabilityResult",
    "transfer_coefficients", "theta_parameterisation", "physical_parameterisation",
    "initial_model", "step_response_parameters", "estimate_frequency_response",
    "resonance_parameters", "low_frequency_parameters", "transfer_parameters_from_experiments",
    "solve_coefficient_equations", "coefficient_equations_residual", "StepResponseEstimate",
    "FrequencyResponseEstimate", "ResonanceEstimate",
    "RigidJointIDIM", "RigidJointModel", "EMPSRecord", "load_emps", "simulate_emps",
    "simulate_rigid_closed_loop", "ClosedLoopSimulation",
]

# chapter 7: resolver ripple and friction from dedicated runs
from ._resolver import (  # noqa: E402
    ResolverRipple,
    ResolverRippleEstimator,
    differentiated_velocity,
    velocity_ripple,
)

__all__ += ["ResolverRipple", "ResolverRippleEstimator", "differentiated_velocity", "velocity_ripple"]

from ._friction_id import (  # noqa: E402
    ConstantVelocityFriction,
    CoulombViscous,
    RampFriction,
    TorqueRampFriction,
)

__all__ += ["TorqueRampFriction", "RampFriction", "ConstantVelocityFriction", "CoulombViscous"]

# wrench sensing: the tool's load on a wrist force/torque sensor from static poses
from ._tool_load import ToolLoadEstimator  # noqa: E402

__all__ += ["ToolLoadEstimator"]
