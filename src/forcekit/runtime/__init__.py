"""The real-time runtime: a fixed-rate loop, a safety supervisor, robot backends, flight logs.

The controller objects of :mod:`forcekit.control` run here unchanged: the loop
calls the same ``step()`` the simulator calls, against a :class:`RobotBackend`
(the in-process :class:`SimulatedJoint`, several joints as one
:class:`JointGroup`, or your robot's driver), behind a
:class:`Supervisor` enforcing :class:`SafetyLimits`, and writes every cycle to
a flight log that survives a crash (:func:`read_log`).  Identification
experiments run through the same loop: :func:`run_excitation` plays an
excitation as torque or as references of the robot's own servo
(:class:`ServoJoint`) and records the data set ``forcekit identify`` reads.

A robot in another process is one more backend: :class:`UdpBackend` talks to a
:class:`RobotServer` (``forcekit robot-sim``) over the small binary protocol of
:func:`encode`/:func:`decode` (:class:`Hello`, :class:`State`, :class:`Order`,
:class:`Bye`), the robot keeping its own watchdog; with ``clock='locked'`` the
robot advances one period per command and a run is deterministic.

References
----------
Franka Robotics, libfranka: the Franka Control Interface (FCI); KUKA Fast
Research Interface (FRI); ABB Externally Guided Motion (EGM).
"""

from .._core.lazy import lazy_attributes

from ._backend import RobotBackend, SimulatedJoint
from ._group import JointGroup
from ._inject import FAULT_KINDS, InjectedFault, SensorFaults, parse_fault, parse_faults
from ._log import FlightLog, FlightRecorder, read_log
from ._loop import LOG_COLUMNS, LOG_UNITS, LoopReport, log_columns, run_loop
from ._parameters import (DEFAULT_RAMP_PERIODS, Change, ParameterChannel, Schedule, parse_change,
                          run_time_parameters)
from ._protocol import (PROTOCOL_VERSION, Bye, Hello, LinkError, MalformedPacket, Mode, Order,
                        PeerUnreachable, RobotLost, RobotStopped, State, Status, decode, encode)
from ._relay import Impairment, LossyRelay
from ._robot import RobotServer
from ._safety import DROPOUT_CODES, FAULT_CODES, Fault, SafetyLimits, Supervisor
from ._servo import SERVO_MODES, ServoJoint
from ._udp import UdpBackend

# the excitation runner loads forcekit.identification: on first use
_LAZY = {name: "._excite" for name in ("run_excitation", "ExcitationRun", "ExcitationLaw",
                                        "EXCITATION_MODES", "write_dataset")}
__getattr__, __dir__ = lazy_attributes(__name__, _LAZY, globals())

__all__ = ["run_loop", "LoopReport", "LOG_COLUMNS", "LOG_UNITS", "log_columns", "RobotBackend",
           "SimulatedJoint", "JointGroup",
           "SafetyLimits", "Fault", "Supervisor", "FAULT_CODES", "DROPOUT_CODES", "FlightRecorder",
           "FlightLog", "read_log", "SensorFaults", "InjectedFault", "FAULT_KINDS", "parse_fault",
           "parse_faults", "LossyRelay", "Impairment",
           "ParameterChannel", "Schedule", "Change", "parse_change",
           "run_time_parameters", "DEFAULT_RAMP_PERIODS",
           "RobotServer", "UdpBackend", "PROTOCOL_VERSION", "Hello", "State", "Order", "Bye",
           "Mode", "Status", "encode", "decode", "MalformedPacket", "LinkError", "PeerUnreachable",
           "RobotLost", "RobotStopped", "ServoJoint", "SERVO_MODES", *_LAZY]

# wrench sensing: a force/torque sensor's noise, low-pass and bias over any backend with a wrench
from ._wrench_sensor import WrenchSensorEffects  # noqa: E402

__all__ += ["WrenchSensorEffects"]
