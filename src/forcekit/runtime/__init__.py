"""The real-time runtime: a fixed-rate loop, a safety supervisor, robot backends, flight logs.

The controller objects of :mod:`forcekit.control` run here unchanged: the loop
calls the same ``step()`` the simulator calls, against a :class:`RobotBackend`
(the in-process :class:`SimulatedJoint`, several joints as one
:class:`JointGroup`, or your robot's driver), behind a
:class:`Supervisor` enforcing :class:`SafetyLimits`, and writes every cycle to
a flight log that survives a crash (:func:`read_log`).
"""

from ._backend import RobotBackend, SimulatedJoint
from ._group import JointGroup
from ._inject import FAULT_KINDS, InjectedFault, SensorFaults, parse_fault, parse_faults
from ._log import FlightLog, FlightRecorder, read_log
from ._loop import LOG_COLUMNS, LOG_UNITS, LoopReport, log_columns, run_loop
from ._relay import Impairment, LossyRelay
from ._safety import DROPOUT_CODES, FAULT_CODES, Fault, SafetyLimits, Supervisor

__all__ = ["run_loop", "LoopReport", "LOG_COLUMNS", "LOG_UNITS", "log_columns", "RobotBackend",
           "SimulatedJoint", "JointGroup",
           "SafetyLimits", "Fault", "Supervisor", "FAULT_CODES", "DROPOUT_CODES", "FlightRecorder",
           "FlightLog", "read_log", "SensorFaults", "InjectedFault", "FAULT_KINDS", "parse_fault",
           "parse_faults", "LossyRelay", "Impairment"]
