"""Plant, contact and sensor models."""

from ._contact import IRB2000_LEVER_ARM, ContactSpring
from ._friction import JointFriction
from ._presets import irb2000_joint1
from ._sensors import ForceSensor, PositionSensor, SensorModel
from ._two_mass import PhysicalParameters, TransferParameters, TwoMassJoint

__all__ = [
    "TwoMassJoint",
    "PhysicalParameters",
    "TransferParameters",
    "irb2000_joint1",
    "ContactSpring",
    "IRB2000_LEVER_ARM",
    "JointFriction",
    "PositionSensor",
    "ForceSensor",
    "SensorModel",
]

from ._model_file import load_model, save_model  # noqa: E402  (model files, TOML)
from ._fit_two_mass import TwoMassFit, fit_two_mass  # noqa: E402  (polynomial -> two-mass)

__all__ += ["save_model", "load_model", "fit_two_mass", "TwoMassFit"]

from ._lti_plant import PlantConversion, as_plant, two_mass_from_lti  # noqa: E402  (python-control systems)

__all__ += ["PlantConversion", "two_mass_from_lti", "as_plant"]
