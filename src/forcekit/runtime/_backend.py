"""Robot backends of the runtime: what the fixed-rate loop reads from and writes to.

A backend is an object with four methods (:class:`RobotBackend`)::

    backend.start(Ts, n_cycles)       # before the first cycle
    fresh = backend.read(m)           # fill the positions and forces of m (and the true states if allowed)
    backend.write(torque)             # the command of this cycle (Nm), held until the next
    backend.stop()                    # protective stop or end: no torque, brakes if any

``m`` is the measurement vector of ``SignalLayout(backend.n_joints)`` (one
joint unless the backend says otherwise), filled with the builder of
:mod:`forcekit.control` (``put_joint``, ``put_true_state``); with several
joints ``torque`` is an array of one torque per joint.

and, optionally, ``backend.warm_up()``: called after ``start`` and before the
loop's clock starts, to pay first-call costs (connections, compiled code, the
contact path of a simulation) without moving the robot.  The loop writes zero
torque itself before every ``stop()``.

:class:`SimulatedJoint` is the in-process backend: the two-mass joint with
contact and sensor models, advanced exactly over one period per ``write`` by the
same propagation as the Python simulator (:class:`~forcekit.simulation.PlantStepper`),
so a loop over it reproduces :func:`~forcekit.simulation.simulate`.  A
networked robot implements the same four methods.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod

import numpy as np


from .._core.errors import DivergenceError, ParameterError
from ..control import SignalLayout, put_joint, put_true_state
from .._core.expm import expm_scaled
from ..simulation import PlantStepper, as_world, prepare

_NOT_GIVEN = object()   # a World keyword the caller did not pass (the older form passes some)

#: Most cycles a SimulatedJoint prepares (it keeps its whole horizon in memory, ~100
#: bytes a cycle): 2**23, 11.6 h at 200 Hz, 2.3 h at 1 kHz.
MAX_SIMULATED_CYCLES = 2**23

__all__ = ["RobotBackend", "SimulatedJoint"]

_ONE_JOINT = SignalLayout(1)


class RobotBackend(ABC):
    """The interface between the loop and a robot (simulated or real)."""

    #: True if ``read`` may fill the true state (simulated backends, analysis only).
    provides_true_state: bool = False
    #: Number of joints: the size of the measurement ``read`` fills and of the torques ``write`` takes.
    n_joints: int = 1
    #: What ``write`` takes: ``"torque"`` (Nm), or ``"position"`` (rad) / ``"velocity"`` (rad/s)
    #: references of the robot's own servo (:class:`~forcekit.runtime.ServoJoint`).  The loop
    #: writes zero before ``stop()`` only to a torque backend: a zero reference is a place to
    #: go, not a stop (a reference backend's ``stop()`` removes the torque itself).
    command_mode: str = "torque"

    @property
    def layout(self) -> SignalLayout:
        """The measurement ``read`` fills: ``SignalLayout(n_joints)`` unless the backend adds a
        wrench (then its ``read`` fills the wrench slots too)."""
        return SignalLayout(self.n_joints) if self.n_joints != 1 else _ONE_JOINT

    @abstractmethod
    def start(self, Ts: float, n_cycles: int) -> None:
        """Prepare for ``n_cycles`` cycles of period ``Ts`` (s)."""

    @abstractmethod
    def read(self, m: np.ndarray) -> bool:
        """Fill this cycle's measurement into ``m``; False if no fresh one arrived."""

    @abstractmethod
    def write(self, torque) -> None:
        """Apply the motor torque (Nm; one per joint with several) until the next cycle."""

    @abstractmethod
    def stop(self) -> None:
        """Remove the torque (and engage brakes): called once, at the end or on a fault."""

    def warm_up(self) -> None:  # noqa: B027 - optional, a no-op by default
        """Pay first-call costs before the clock starts, without moving the robot."""


class SimulatedJoint(RobotBackend):
    """The joint of :func:`~forcekit.simulation.simulate` as a robot backend.

    ``SimulatedJoint(world)`` runs a :class:`~forcekit.simulation.World` (the
    plant, contact, surface, friction, sensors, external force, physics step
    and initial state); the older form ``SimulatedJoint(model, contact=...,
    surface=..., ...)`` builds the World from the plant and those keywords,
    as :func:`~forcekit.simulation.simulate` does.  ``divergence_limit`` is as
    for ``simulate``; ``allow_true_state`` lets ``read`` fill the true state
    (for laws with ``velocity='true'``; a real robot cannot).

    Attributes
    ----------
    world : World
        What the simulated robot meets.
    states : ndarray (cycles + 1, 4)
        True plant states at every cycle read so far (after :meth:`start`).
    events : list of (float, float)
        Located contact switches (time s, new mode).
    """

    def __init__(self, world, *, contact=_NOT_GIVEN, surface=_NOT_GIVEN, x0=_NOT_GIVEN,
                 position_sensor=_NOT_GIVEN, force_sensor=_NOT_GIVEN, external_force=_NOT_GIVEN,
                 dt=_NOT_GIVEN, divergence_limit=1e6, friction=_NOT_GIVEN,
                 allow_true_state: bool = False) -> None:
        if not isinstance(allow_true_state, bool):
            raise ParameterError(f"allow_true_state = {allow_true_state!r}: expected True or False")
        given = {name: value for name, value in dict(
            contact=contact, surface=surface, x0=x0, position_sensor=position_sensor,
            force_sensor=force_sensor, external_force=external_force, dt=dt,
            friction=friction).items() if value is not _NOT_GIVEN}
        self.world = world = as_world(world, given, where="SimulatedJoint")
        self.model = world.plant
        self.divergence_limit = divergence_limit
        self.provides_true_state = allow_true_state
        self._run = None
        self.stopped = False
        # validate now, with a nominal period, so a bad world fails before any loop starts
        nominal = 1.0 if world.dt is None else world.dt
        prepare(world, nominal, duration=nominal, divergence_limit=divergence_limit,
                allow_true_state=False)

    def start(self, Ts: float, n_cycles: int) -> None:
        if n_cycles > MAX_SIMULATED_CYCLES:
            raise ParameterError(
                f"duration = {n_cycles * Ts:.6g} s is {n_cycles} cycles at Ts = {Ts:g} s: the simulated "
                f"joint prepares its whole horizon in memory and holds at most {MAX_SIMULATED_CYCLES} "
                f"cycles ({MAX_SIMULATED_CYCLES * Ts:.6g} s at this period); expected a shorter "
                "duration (a real robot's backend has no such limit: the loop streams to its log)")
        self._run = prepare(self.world, Ts, duration=n_cycles * Ts,
                            divergence_limit=self.divergence_limit,
                            allow_true_state=self.provides_true_state)
        self._plant = PlantStepper(self._run, compiled=True)
        n = self._run.grid.n_samples + 1
        self._q_sensor = self._run.position_sensor.start(Ts, n)
        self._f_sensor = self._run.force_sensor.start(Ts, n)
        self._x = self._run.x0.copy()
        self._k = 0
        self._n_cycles = n_cycles
        self._states = np.full((n, self._x.size), np.nan)
        self._forces = np.full(n, np.nan)
        self._states[0], self._forces[0] = self._x, self._plant.force(self._x, 0)
        self.stopped = False

    def _started(self):
        if self._run is None:
            raise ParameterError("SimulatedJoint: start(Ts, n_cycles) must come before read/write")
        return self._run

    def read(self, m: np.ndarray) -> bool:
        run = self._started()
        x, k = self._x, self._k
        if k >= self._states.shape[0]:
            raise ParameterError(f"SimulatedJoint: read beyond the {self._states.shape[0]} "
                                 "cycles it was started for")
        force = self._forces[k]          # recorded with the state by start() or write()
        # the reference slot is the loop's to fill
        put_joint(m, 1, 0, self._q_sensor.measure(float(x[0]), k), self._f_sensor.measure(force, k),
                  math.nan)
        put_true_state(m, 1, 0, x, run.allow_true_state)
        return True

    def warm_up(self) -> None:
        """Load the compiled plant step and the exponential of the contact path, moving nothing."""
        run = self._started()
        expm_scaled(run.Maug[-1], 0.5 * run.grid.h)
        PlantStepper(run, compiled=True).advance(np.array(self._x, dtype=float), 0.0, 0)

    def write(self, torque: float) -> None:
        run = self._started()
        if self._k >= self._n_cycles:       # the simulated world ends with the run it was started for
            return
        x = self._plant.advance(self._x, float(torque), self._k)
        self._k += 1
        if not np.all(np.abs(x) <= run.divergence_limit):
            raise DivergenceError(f"the simulated joint diverged at t = {self._k * run.grid.Ts:.6g} s "
                                  f"(a state exceeded {run.divergence_limit:g})",
                                  time=self._k * run.grid.Ts)
        self._x = x
        # recorded here too, so the state after a last (zero) write shows without a read
        self._states[self._k] = x
        self._forces[self._k] = self._plant.force(x, self._k)

    def stop(self) -> None:
        self.stopped = True

    @property
    def states(self) -> np.ndarray:
        self._started()
        return self._states[: self._k + 1].copy()

    @property
    def forces(self) -> np.ndarray:
        """True end-effector forces (N) at every cycle read so far."""
        self._started()
        return self._forces[: self._k + 1].copy()

    @property
    def events(self) -> list:
        self._started()
        return list(self._plant.events)
