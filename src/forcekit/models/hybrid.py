"""The models' hybrid semantics as plain numeric functions: guards, forces, mode switches, sensors.

Each model owns its functions (written in its module, scalars and arrays in, no
Python objects); this module gathers them for the simulation engines.  The
Python engine calls them as they are; :mod:`forcekit.models.kernels` holds their
twins compiled from the same source by ``numba.njit``.

* contact (:class:`~forcekit.models.ContactSpring`, eq. (5.1)): :func:`contact_guard`
  (direction :data:`CONTACT_GUARD_DIRECTION`), :func:`contact_force`;
* stick-slip friction (:class:`~forcekit.models.JointFriction`): :func:`holding_torque`,
  :func:`motor_guard` (direction :data:`MOTOR_GUARD_DIRECTION`), :func:`settle`,
  :func:`switch_motor`, :func:`initial_motor_mode`;
* sensors (:class:`~forcekit.models.PositionSensor`, :class:`~forcekit.models.ForceSensor`):
  :func:`quantise` (half up), :func:`position_measure`, :func:`force_filter`.

References
----------
Drake, ``systems::WitnessFunction`` (guards declared once, with a direction).
"""

from ._contact import (
    CONTACT_GUARD_DIRECTION,
    CROSSES_ZERO,
    POSITIVE_THEN_NEGATIVE,
    contact_force,
    contact_guard,
)
from ._friction import (
    MOTOR_GUARD_DIRECTION,
    holding_torque,
    initial_motor_mode,
    motor_guard,
    settle,
    switch_motor,
)
from ._sensors import force_filter, position_measure, quantise

__all__ = [
    "CROSSES_ZERO",
    "POSITIVE_THEN_NEGATIVE",
    "CONTACT_GUARD_DIRECTION",
    "MOTOR_GUARD_DIRECTION",
    "contact_guard",
    "contact_force",
    "holding_torque",
    "motor_guard",
    "settle",
    "switch_motor",
    "initial_motor_mode",
    "quantise",
    "position_measure",
    "force_filter",
]
