"""Compiled twins of the models' hybrid semantics (:mod:`forcekit.models.hybrid`), for Numba engines.

Importing this module loads Numba.  Every function here is the plain function
of the same name compiled unchanged (:func:`forcekit._core.jit.twin`), so the
compiled and the Python engines run one source.
"""

from .._core.jit import twin
from . import hybrid as _plain

contact_guard = twin(_plain.contact_guard)
contact_force = twin(_plain.contact_force)
holding_torque = twin(_plain.holding_torque)
motor_guard = twin(_plain.motor_guard)
settle = twin(_plain.settle)
switch_motor = twin(_plain.switch_motor)
initial_motor_mode = twin(_plain.initial_motor_mode)
quantise = twin(_plain.quantise)
position_measure = twin(_plain.position_measure)
force_filter = twin(_plain.force_filter)

__all__ = ["contact_guard", "contact_force", "holding_torque", "motor_guard", "settle",
           "switch_motor", "initial_motor_mode", "quantise", "position_measure", "force_filter"]
