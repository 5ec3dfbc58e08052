"""What a controller's robot meets: the plant and its physical surroundings, as one value.

A :class:`World` is everything :func:`~forcekit.simulation.simulate` needs apart
from the controller and the run's options (duration, reference, limits, engine):
the plant, the contact and its surface, friction, the sensors, an external
force, the physics step and the initial state.  The same value feeds
:func:`~forcekit.simulation.simulate_batch`, the runtime's
:class:`~forcekit.runtime.SimulatedJoint` and the scenario files
(:attr:`forcekit.studies.RunSpec.world`).

References
----------
Henriksson 2000, eq. (4.5) (the plant), eq. (5.1) (the contact), sec. 7.1-7.2
(sensors and friction); dm_control's ``Physics``/``Environment`` split (the world
separate from the agent).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, fields
from typing import Any, Union

import numpy as np

from .._core.errors import ParameterError, SamplingError
from ..models import ContactSpring, ForceSensor, JointFriction, PositionSensor, SensorModel, as_plant
from ..signals import Constant, Signal, as_signal, describe

__all__ = ["World", "as_world", "ideal_sensor"]

# a number, a Signal, samples (t, values) or a function f(t) -> float (see signals.as_signal)
SignalLike = Union[float, Signal, tuple, Callable[[float], float]]
_NO_SURFACE = Constant(math.inf)
_NO_FORCE = Constant(0.0)


@dataclass(frozen=True)
class World:
    """The plant and what it meets, in one immutable value.

    Parameters
    ----------
    plant : TwoMassJoint, control.StateSpace or control.TransferFunction
        The plant: an object with ``A``, ``B``, ``B_load`` (states [motor pos,
        motor vel, arm pos, arm vel]), or a python-control system read as the
        two-mass joint of eq. (4.5) (see :func:`~forcekit.models.two_mass_from_lti`;
        read once, here).
    contact : ContactSpring, optional
        The surface model; None for free motion.  A ``ContactSpring`` pushes the
        arm back through its ``lever_arm`` (default 0.006 m);
        ``ContactSpring.measuring_only(k)`` is the analysis model of (5.8)-(5.9).
    surface : float, Signal, (t, values) or callable
        Surface position xc (rad), possibly moving; stored as a
        :class:`~forcekit.signals.Signal`.  Default inf: no surface.  A finite
        or moving surface needs a ``contact`` (without one it would act on
        nothing, so it is refused rather than dropped).
    friction : JointFriction, optional
        Coulomb friction with stiction on the motor (sec. 7.2); None for none.
    position_sensor, force_sensor : SensorModel, optional
        Sensor models; None (the default) is the ideal :class:`PositionSensor`
        / :class:`ForceSensor`.  Any object with ``start(Ts, n_samples)`` runs
        in the Python engine.
    external_force : float, Signal, (t, values) or callable
        A force on the end effector (N), positive like the contact force; it
        acts through ``contact.lever_arm``, so a non-zero one needs a
        ``contact`` (``ContactSpring(lever_arm=...)`` with ``surface`` at inf).
    dt : float, optional
        The physics step (s); the controller period must be a whole multiple of
        it.  None: one step per controller period.
    x0 : sequence of float, optional
        Initial plant state [phi1 (rad), w1 (rad/s), phi2 (rad), w2 (rad/s)];
        None: at rest at 0.

    Raises
    ------
    ParameterError
        A field out of its domain, naming the field (``World.contact = ...``);
        :class:`~forcekit.SamplingError` for a bad ``dt``.

    Examples
    --------
    >>> from forcekit.models import ContactSpring, irb2000_joint1
    >>> world = World(irb2000_joint1(), contact=ContactSpring(k=5.0), surface=7.0)
    >>> import dataclasses
    >>> stiffer = dataclasses.replace(world, contact=ContactSpring(k=50.0))
    >>> stiffer.contact.k
    50.0
    """

    plant: Any
    contact: ContactSpring | None = None
    surface: Signal = _NO_SURFACE
    friction: JointFriction | None = None
    position_sensor: SensorModel = field(default_factory=PositionSensor)
    force_sensor: SensorModel = field(default_factory=ForceSensor)
    external_force: Signal = _NO_FORCE
    dt: float | None = None
    x0: tuple[float, ...] | None = None

    def __post_init__(self) -> None:
        try:
            joint, conversion = as_plant(self.plant)
        except ParameterError as exc:
            raise ParameterError(f"World.plant: {exc}") from None
        # the plant as the engines run it, read once (a python-control system is converted)
        object.__setattr__(self, "_joint", joint)
        object.__setattr__(self, "_conversion", conversion)
        if self.contact is not None and not isinstance(self.contact, ContactSpring):
            raise ParameterError(f"World.contact = {self.contact!r}: expected a ContactSpring or None "
                                 "(contact = None is free motion)")
        object.__setattr__(self, "surface", as_signal("surface", self.surface))
        no_surface = isinstance(self.surface, Constant) and self.surface.level == math.inf
        if self.contact is None and not no_surface:
            raise ParameterError(
                f"World.surface = {_signal_text(self.surface, 'rad')} is given but contact = None: "
                "expected a contact (e.g. ContactSpring(k=5.0)) for the surface to act through, "
                "or surface = inf for free motion")
        if self.friction is not None and not isinstance(self.friction, JointFriction):
            raise ParameterError(f"World.friction = {self.friction!r}: expected a JointFriction or None")
        for name, default in (("position_sensor", PositionSensor), ("force_sensor", ForceSensor)):
            sensor = getattr(self, name)
            if sensor is None:
                object.__setattr__(self, name, default())
            elif type(sensor) is not default and not isinstance(sensor, SensorModel):  # Protocol check: ~9 us
                raise ParameterError(f"World.{name} = {sensor!r}: expected a sensor model "
                                     "(with start(Ts, n)), e.g. a PositionSensor or ForceSensor")
        object.__setattr__(self, "external_force", as_signal("external_force", self.external_force))
        if self.contact is None and isinstance(self.external_force, Constant) and self.external_force.level:
            raise ParameterError(
                "World.external_force is given but contact = None: expected "
                "contact=ContactSpring(lever_arm=...) to say how the force reaches the arm "
                "(surface may stay at inf)")
        if self.dt is not None:
            dt = self.dt
            if isinstance(dt, bool) or not isinstance(dt, (int, float, np.integer, np.floating)) \
                    or not math.isfinite(dt) or dt <= 0:
                raise SamplingError(f"World.dt = {dt!r}: expected a physics step > 0 (s), "
                                    "or None for one step per controller period")
            object.__setattr__(self, "dt", float(dt))
        if self.x0 is not None:
            n = np.asarray(joint.A).shape[0]
            try:
                x0 = np.array(self.x0, dtype=float).reshape(-1)
            except (TypeError, ValueError):
                x0 = None
            if x0 is None or x0.shape != (n,) or not np.all(np.isfinite(x0)):
                raise ParameterError(f"World.x0 = {describe(self.x0)}: expected {n} finite initial "
                                     "states [phi1, w1, phi2, w2] (rad, rad/s), or None for rest at 0")
            object.__setattr__(self, "x0", tuple(float(x) for x in x0))

    # --- what the engines read -------------------------------------------------
    @property
    def joint(self):
        """The plant as the engines run it (a python-control system read as (4.5))."""
        return self._joint

    @property
    def plant_conversion(self):
        """How a python-control plant was read (:class:`~forcekit.models.PlantConversion`), or None."""
        return self._conversion

    # --- text ----------------------------------------------------------------
    def describe(self) -> str:
        """The world, one field a line, with units."""
        rows = [(name.replace("_", " "), text) for name, text in self._texts().items()]
        width = max(len(name) for name, _ in rows)
        return "\n".join(["World"] + [f"  {name:<{width}}  {text}" for name, text in rows])

    def __repr__(self) -> str:
        return "World(" + ", ".join(f"{name}={text}" for name, text in self._texts().items()) + ")"

    def _texts(self) -> dict[str, str]:
        return {"plant": _plant_text(self.plant, self._conversion),
                "contact": _contact_text(self.contact),
                "surface": _signal_text(self.surface, "rad"),
                "friction": _friction_text(self.friction),
                "position_sensor": _sensor_text(self.position_sensor),
                "force_sensor": _sensor_text(self.force_sensor),
                "external_force": _signal_text(self.external_force, "N"),
                "dt": ("None (one physics step per controller period)" if self.dt is None
                       else f"{self.dt:g} s"),
                "x0": ("None (at rest at 0)" if self.x0 is None else
                       "[" + ", ".join(f"{x:g} {u}" for x, u in zip(self.x0, _STATE_UNITS)) + "]")}


_STATE_UNITS = ("rad", "rad/s", "rad", "rad/s")


def _plant_text(plant, conversion) -> str:
    name = getattr(plant, "name", "")
    text = type(plant).__name__ + (f" {name!r}" if isinstance(name, str) and name else "")
    return text + (" (read as the two-mass joint of eq. (4.5))" if conversion is not None else "")


def _contact_text(contact: ContactSpring | None) -> str:
    if contact is None:
        return "None (free motion)"
    how = "pushes back" if contact.acts_on_arm else "measuring only"
    return (f"ContactSpring(k={contact.k:g} N/rad, damping={contact.damping:g} N s/rad, "
            f"lever_arm={contact.lever_arm:g} m; {how})")


def _signal_text(signal: Signal, unit: str) -> str:
    if isinstance(signal, Constant):
        return f"{signal.level:g} {unit}" + (" (no surface)" if signal.level == math.inf else "")
    return f"{signal!r} ({unit})"


def _friction_text(friction: JointFriction | None) -> str:
    if friction is None:
        return "None"
    return (f"JointFriction(coulomb={friction.coulomb:g} Nm, static={friction.static:g} Nm, "
            f"viscous={friction.viscous:g} Nm s/rad)")


def ideal_sensor(sensor) -> bool:
    """Whether a sensor is a built-in one that measures exactly (no noise, filter, steps, ripple)."""
    if type(sensor) is PositionSensor:
        return sensor.is_ideal
    if type(sensor) is ForceSensor:
        return sensor.noise_std == 0 and sensor.time_constant == 0 and sensor.resolution == 0
    return False


def _sensor_text(sensor) -> str:
    if ideal_sensor(sensor):
        return f"{type(sensor).__name__} (ideal)"
    if type(sensor) is PositionSensor:
        ripple = ", ".join(f"({k}, {a:g} rad, {b:g} rad)" for k, a, b in sensor.ripple)
        return (f"PositionSensor(noise_std={sensor.noise_std:g} rad, resolution={sensor.resolution:g} rad, "
                f"ripple=[{ripple}], seed={sensor.seed})")
    if type(sensor) is ForceSensor:
        return (f"ForceSensor(noise_std={sensor.noise_std:g} N, time_constant={sensor.time_constant:g} s, "
                f"resolution={sensor.resolution:g} N, seed={sensor.seed})")
    return repr(sensor)


_FIELDS = tuple(f.name for f in fields(World) if f.name != "plant")


def as_world(world_or_plant: Any, given: Mapping[str, Any], *, where: str) -> World:
    """The World of a call that takes either a World or a plant with the World's keywords.

    ``given`` holds only the keywords the caller passed (the old keyword form):
    with a World they are refused (say it with ``dataclasses.replace``); with a
    plant they build the World, the one place the old form becomes the new.
    """
    if isinstance(world_or_plant, World):
        if given:
            name = next(iter(given))
            raise ParameterError(
                f"{where}: {name} is given with a World: expected "
                f"dataclasses.replace(world, {name}=...), or a plant with the keywords")
        return world_or_plant
    unknown = set(given) - set(_FIELDS)
    if unknown:  # pragma: no cover - the callers' signatures name the fields
        raise ParameterError(f"{where}: {sorted(unknown)} are not World fields ({', '.join(_FIELDS)})")
    return World(world_or_plant, **given)
