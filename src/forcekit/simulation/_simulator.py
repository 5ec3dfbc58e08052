"""The sampled-data hybrid simulator: continuous plant, discrete controller.

The controller runs at its period Ts and its command is held (zero-order hold).
Between samples the linear plant is propagated exactly by matrix exponentials;
when the contact switches inside a step the switch time is located by root
finding on the contact guard and the propagation restarts there in the new mode.

References
----------
Henriksson 2000, ch. 5 and Appendix C (the Simulink set-up this reproduces);
C. F. Van Loan, "Computing integrals involving the matrix exponential", IEEE TAC
23(3), 1978 (exact sampling with held inputs).
"""

from __future__ import annotations

import math
import threading
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

from .._core import validate as v
from .._core.errors import DivergenceError, ParameterError
from ..control import Controller, SignalLayout, put_joint, put_time, put_true_state
from ..control.kernels import kernel_arguments
from ..models import (ContactSpring, ForceSensor, JointFriction, PlantConversion, PositionSensor, SensorModel,
                      TwoMassJoint)
from ..signals import Constant, Signal, Sinusoid, Steps, as_signal, describe
from . import _kernel
from .._core.budget import check_run_size
from ._plan import Grid, sample_count, step_matrices, substeps
from ._result import SimulationResult
from ._setup import cached_plan
from ._stepper import PlantStepper
from ._world import SignalLike, World, as_world

__all__ = ["simulate", "prepare", "Engine"]

Engine = Literal["compiled", "python"]
_NO_CONTACT = ContactSpring.measuring_only(k=1.0)  # free motion: nothing to locate
# Memory a run holds per controller sample (the engine's buffers and the result's
# read-only copies: t, 4 states, command, force, two measurements, sensor noise)
# and per internal step (the time grid and the sampled surface and force).
_BYTES_PER_SAMPLE = 160
_BYTES_PER_STEP = 48


@dataclass(frozen=True)
class _Run:
    """Everything both engines need, prepared and validated once."""

    grid: Grid
    Am: np.ndarray
    E: np.ndarray
    Maug: np.ndarray
    Phi: np.ndarray
    Gam: np.ndarray
    x0: np.ndarray
    contact: ContactSpring
    xc: np.ndarray
    xcd: np.ndarray
    fext: np.ndarray
    ref: np.ndarray
    position_sensor: SensorModel
    force_sensor: SensorModel
    q_noise: np.ndarray
    f_noise: np.ndarray
    allow_true_state: bool
    torque_limit: float
    divergence_limit: float
    friction: JointFriction | None = None
    Phi_stick: np.ndarray | None = None       # per contact mode, the motor held (stick)
    Gam_stick: np.ndarray | None = None
    Maug_stick: np.ndarray | None = None
    hold_row: np.ndarray | None = None        # holding torque = -(hold_row x) - u
    plant_conversion: PlantConversion | None = None   # a python-control plant, read as (4.5)


def _sampled(sig: Signal, t: np.ndarray, what: str, deriv: bool = False) -> np.ndarray:
    f = sig.derivative if deriv else sig.value
    vals = np.asarray(f(t), dtype=float)
    if vals.shape != t.shape:
        raise ParameterError(f"{what}: the signal returned shape {vals.shape} for {t.shape} times")
    if np.all(vals == vals[0]) and not np.isnan(vals[0]):
        return vals[:1].copy()  # constant: one value serves every step
    if np.any(np.isnan(vals)):
        raise ParameterError(f"{what}: the signal returned NaN")
    return vals


def _noise(sensor, n: int) -> np.ndarray:
    """Noise of a built-in sensor for the compiled engine (one zero when noise-free)."""
    if isinstance(sensor, (PositionSensor, ForceSensor)) and sensor.noise_std:
        return sensor.noise(n)
    return np.zeros(1)


def prepare(world: World, Ts: float, *, duration: float, uses_true_state: bool = False,
            reference: SignalLike = 0.0, torque_limit: float = math.inf, divergence_limit: float = 1e6,
            allow_true_state: bool | None = None) -> _Run:
    """The arrays both engines (and the runtime's simulated joint) run on, validated once.

    Parameters
    ----------
    world : World
        The plant and what it meets.
    Ts : float
        The controller period (s); ``world.dt`` must divide it.
    duration : float
        Simulated time (s).
    uses_true_state : bool
        Whether the controller reads the true state (``velocity='true'``).
    reference, torque_limit, divergence_limit, allow_true_state
        As for :func:`simulate`.
    """
    if not isinstance(world, World):
        raise ParameterError(f"world = {type(world).__name__}: expected a World")
    n_sub, h = substeps(Ts, world.dt)
    grid = Grid(Ts=float(Ts), h=h, n_sub=n_sub, n_samples=sample_count(duration, Ts))
    check_run_size(duration, grid.Ts, grid.n_samples + 1, bytes_per_sample=_BYTES_PER_SAMPLE,
                   n_steps=grid.n_samples * n_sub + 1, bytes_per_step=_BYTES_PER_STEP)
    contact, friction = world.contact, world.friction
    contact_used = contact if contact is not None else _NO_CONTACT
    surface = world.surface              # at inf without a contact (the World refuses others)
    model, conversion = world.joint, world.plant_conversion
    A, B, B_load = np.asarray(model.A), np.asarray(model.B), np.asarray(model.B_load)
    n = A.shape[0]
    x0 = np.zeros(n) if world.x0 is None else np.array(world.x0, dtype=float)
    # the matrix exponentials, once per plant, contact, friction and step (copied: the run is the caller's)
    mats = step_matrices(A, B, B_load, contact_used.k, contact_used.damping, contact_used.lever_arm,
                         None if friction is None else friction.viscous, h)
    Am, E, Maug, Phi, Gam = (np.array(a) for a in (mats.Am, mats.E, mats.Maug, mats.Phi, mats.Gam))
    stick, hold_row = None, None
    if friction is not None:
        stick = tuple(np.array(a) for a in (mats.Phi_stick, mats.Gam_stick, mats.Maug_stick))
        hold_row = np.array(mats.hold_row)
    t_int, t_smp = grid.t_internal, grid.t_samples
    xc = _sampled(surface, t_int, "surface")
    xcd = _sampled(surface, t_int, "surface", deriv=True)
    if not np.all(np.isfinite(xcd)):
        raise ParameterError("surface: expected a finite surface velocity")
    ref = _sampled(as_signal("reference", reference), t_smp, "reference")
    if not np.all(np.isfinite(ref)):
        raise ParameterError(f"reference = {describe(reference)}: expected finite values")
    fext = _sampled(world.external_force, t_int, "external_force")
    if contact is None and np.any(fext != 0):
        raise ParameterError(
            "external_force is given but contact = None: expected contact=ContactSpring(lever_arm=...) "
            "to say how the force reaches the arm (surface may stay at inf)")
    position_sensor, force_sensor = world.position_sensor, world.force_sensor
    needs_truth = bool(uses_true_state)
    if allow_true_state is None:
        allow_true_state = needs_truth
    if needs_truth and not allow_true_state:
        raise ParameterError(
            "allow_true_state = False, but the controller reads the true state "
            "(velocity='true'): expected allow_true_state=True or velocity='derivative'"
        )
    n_meas = grid.n_samples + 1
    return _Run(
        grid=grid, Am=Am, E=E, Maug=Maug, Phi=Phi, Gam=Gam, x0=x0, contact=contact_used,
        xc=xc, xcd=xcd, fext=fext, ref=ref,
        position_sensor=position_sensor, force_sensor=force_sensor,
        q_noise=_noise(position_sensor, n_meas),
        f_noise=_noise(force_sensor, n_meas),
        allow_true_state=bool(allow_true_state),
        torque_limit=v.positive("torque_limit", torque_limit, allow_inf=True),
        divergence_limit=v.positive("divergence_limit", divergence_limit),
        friction=friction,
        Phi_stick=None if stick is None else stick[0],
        Gam_stick=None if stick is None else stick[1],
        Maug_stick=None if stick is None else stick[2],
        hold_row=hold_row,
        plant_conversion=conversion,
    )


class _NotGiven:
    """The default of a World keyword of :func:`simulate`: taken from the World."""

    def __repr__(self) -> str:
        return "<World default>"


_NOT_GIVEN: Any = _NotGiven()
def world_of(world_or_model, keywords: dict[str, Any], where: str) -> World:
    """The World of a call: given, or built from the model and the keywords passed.

    The older form's World is built once per plant and keywords of immutable values
    (the same objects, or equal numbers), so that its repeated calls find their plan.
    """
    given = {name: value for name, value in keywords.items() if value is not _NOT_GIVEN}
    if type(world_or_model) is not TwoMassJoint:
        return as_world(world_or_model, given, where=where)
    try:
        key = (id(world_or_model), *((name, _keyword_key(value)) for name, value in given.items()))
    except TypeError:
        return as_world(world_or_model, given, where=where)
    hit = _WORLDS.get(key)
    if hit is not None and hit[0] is world_or_model and all(
            hit[1].get(name) is value or type(value) in _BY_VALUE for name, value in given.items()):
        return hit[2]
    world = as_world(world_or_model, given, where=where)
    # the plant and keyword objects are held so that their ids are not reused while kept
    with _WORLDS_LOCK:
        _WORLDS[key] = (world_or_model, given, world)
        while len(_WORLDS) > _WORLD_CACHE_SIZE:
            del _WORLDS[next(iter(_WORLDS))]
    return world


_WORLD_CACHE_SIZE = 32
_WORLDS: dict[tuple, tuple] = {}
_WORLDS_LOCK = threading.Lock()
_NUMBERS = (float, int, bool, type(None))
_BY_VALUE = (*_NUMBERS, tuple)   # keyed by value (tuples: of numbers only)
_FROZEN_KEYWORDS = (ContactSpring, JointFriction, PositionSensor, ForceSensor, Constant, Steps, Sinusoid)


def _keyword_key(value):
    """Numbers by value (with their type, and -0.0 apart from 0.0), frozen values by identity."""
    t = type(value)
    if t is float:
        return (t, value, math.copysign(1.0, value))
    if t in _NUMBERS:
        return (t, value)
    if t in _FROZEN_KEYWORDS:
        return (t, id(value))
    if t is tuple and all(type(x) in _NUMBERS for x in value):
        return (t, tuple(_keyword_key(x) for x in value))
    raise TypeError("not cached")


def simulate(world, controller, *, duration: float, reference: SignalLike = 0.0,
             contact: ContactSpring | None = _NOT_GIVEN, surface: SignalLike = _NOT_GIVEN,
             x0=_NOT_GIVEN, position_sensor: PositionSensor | None = _NOT_GIVEN,
             force_sensor: ForceSensor | None = _NOT_GIVEN, external_force: SignalLike = _NOT_GIVEN,
             dt: float | None = _NOT_GIVEN, torque_limit: float = math.inf,
             divergence_limit: float = 1e6, allow_true_state: bool | None = None,
             engine: Engine = "compiled", max_events: int = 10_000,
             meta: dict[str, Any] | None = None,
             friction: JointFriction | None = _NOT_GIVEN) -> SimulationResult:
    """Simulate a joint under a discrete controller, with contact.

    ``simulate(world, controller, duration=..., reference=...)`` runs a
    :class:`World`; the older form ``simulate(model, controller, contact=...,
    surface=..., ...)`` builds the World from the plant and those keywords
    (``contact``, ``surface``, ``friction``, ``position_sensor``,
    ``force_sensor``, ``external_force``, ``dt``, ``x0``; their defaults are
    the World's) and runs the same.

    Parameters
    ----------
    world : World, or TwoMassJoint, control.StateSpace or control.TransferFunction
        The plant and what it meets (:class:`World`), or the plant alone (the
        older form): any object with ``A``, ``B``, ``B_load`` (states [motor pos,
        motor vel, arm pos, arm vel]), or a python-control system with inputs
        named ``'tau'`` (and ``'load'``) and output ``'phi1'`` (and ``'phi2'``),
        in any coordinates: it is read as the two-mass joint of eq. (4.5) by
        :func:`~forcekit.models.two_mass_from_lti` (refused, naming why, if it
        is not one) and ``result.meta['plant']`` records the thetas, what fixed
        the seventh and the discrepancy.
    controller : Controller
        A discrete controller; its ``Ts`` (s) is the sample period.
    duration : float
        Simulated time (s).
    reference : float, Signal, (t, values) or callable
        The controller's reference (rad or N), read at the samples: a number, a
        :class:`~forcekit.signals.Signal`, samples with their times ``(t, values)``
        (linear between them, :class:`~forcekit.signals.Interpolated`) or a
        function ``f(t) -> float`` (:func:`~forcekit.signals.as_signal`).
    contact, surface, friction, position_sensor, force_sensor, external_force, dt, x0
        The older form only, with a plant as ``world``: the fields of
        :class:`World` (see there for their units and defaults).  With a World
        they are refused: say ``dataclasses.replace(world, contact=...)``.
    torque_limit : float
        Actuator saturation (Nm), applied after the controller.
    divergence_limit : float
        Any state beyond this magnitude raises :class:`DivergenceError`.
    allow_true_state : bool, optional
        Let the controller read the true state (default: only if it asks to).
    engine : {'compiled', 'python'}
        'compiled' (built-in controllers, fast) or 'python' (any controller with
        ``Ts``, ``initial_state`` and ``step``; a second implementation).
    max_events : int
        Contact switches kept in ``result.events``.
    meta : dict, optional
        Carried into the result.

    Returns
    -------
    SimulationResult

    Raises
    ------
    SamplingError
        Ts <= 0, duration <= 0, or Ts not a whole multiple of dt.
    DivergenceError
        The state left ``divergence_limit``.
    """
    world = world_of(world, dict(contact=contact, surface=surface, friction=friction,
                                 position_sensor=position_sensor, force_sensor=force_sensor,
                                 external_force=external_force, dt=dt, x0=x0), "simulate")
    if engine == "compiled" and type(max_events) is int and max_events >= 0:
        # set-up paid once: the plan of these (immutable) inputs, built or found
        found = cached_plan(world, controller, duration, reference, torque_limit, divergence_limit,
                            allow_true_state)
        if found is not None:
            return found.run(max_events=max_events, meta=meta)
    run = prepare(world, getattr(controller, "Ts", None), duration=duration,
                  uses_true_state=bool(getattr(controller, "uses_true_state", False)),
                  reference=reference, torque_limit=torque_limit,
                  divergence_limit=divergence_limit, allow_true_state=allow_true_state)
    if engine == "compiled":
        check_compiled(controller, run)
        out = _run_compiled(run, controller, max_events)
    elif engine == "python":
        out = _run_python(run, controller, max_events)
    else:
        raise ParameterError(f"engine = {engine!r}: expected 'compiled' or 'python'")
    g = run.grid
    t = g.t_samples
    xc_s = run.xc if run.xc.size == 1 else run.xc[:: g.n_sub]
    return SimulationResult(
        t=t, x=out["x"], u=np.append(out["u"], np.nan), force=out["f"],
        position_measured=out["qm"], force_measured=out["fm"],
        reference=np.broadcast_to(run.ref, t.shape), surface=np.broadcast_to(xc_s, t.shape),
        events=out["events"], Ts=g.Ts, meta=_meta(run, meta),
    )


def check_compiled(controller, run: _Run) -> None:
    """ParameterError unless the compiled engine can run this controller and these sensors."""
    if not getattr(controller, "has_kernel", False):
        raise ParameterError(
            f"controller = {type(controller).__name__}: the compiled engine takes laws with a "
            "registered kernel (forcekit.control.register_kernel); use engine='python' for your own"
        )
    custom = [n for n, s in (("position_sensor", run.position_sensor), ("force_sensor", run.force_sensor))
              if type(s) not in (PositionSensor, ForceSensor)]
    if custom:
        raise ParameterError(
            f"{custom[0]}: the compiled engine takes the built-in sensor models; "
            "use engine='python' for your own")


def _meta(run: _Run, meta: dict[str, Any] | None) -> dict[str, Any]:
    """The caller's meta, with how a python-control plant was read (theta, discrepancy)."""
    plant = {} if run.plant_conversion is None else {"plant": run.plant_conversion.summary()}
    return {**plant, **(meta or {})}


def _raise_status(status: int, t_fail: float, run: _Run) -> None:
    if status == _kernel.DIVERGED:
        raise DivergenceError(
            f"the closed loop diverged at t = {t_fail:.6g} s (a state exceeded "
            f"{run.divergence_limit:g}): the configuration is unstable",
            time=t_fail,
        )
    if status == _kernel.CHATTER:
        raise DivergenceError(
            f"contact or stick-slip chattering at t = {t_fail:.6g} s: more than "
            f"{_kernel.CHATTER_LIMIT} switches in one internal step",
            time=t_fail,
        )


def _run_compiled(run: _Run, controller: Controller, max_events: int) -> dict[str, np.ndarray]:
    g = run.grid
    n, N = run.x0.size, g.n_samples
    rec = {"x": np.empty((N + 1, n)), "u": np.empty(N), "f": np.empty(N + 1),
           "qm": np.empty(N + 1), "fm": np.empty(N + 1)}
    events = np.empty((max_events, 2))
    cs = controller.initial_state(float(run.x0[0]), float(run.ref[0]))
    kind, user_step = kernel_arguments(controller)
    c = run.contact
    status, n_ev, t_fail, _ = _kernel.run_core(
        run.Phi, run.Gam, run.Maug, run.x0.copy(), g.h, g.n_sub, N,
        # writable (a read-only surface array would compile a second signature of the loop)
        np.array([c.k, c.damping, c.lever_arm]), np.require(run.xc, requirements="W"),
        np.require(run.xcd, requirements="W"), run.fext,
        kind, controller.parameters(), cs,
        run.position_sensor.harmonics_array(), run.position_sensor.resolution, run.q_noise,
        run.force_sensor.pole(g.Ts), run.force_sensor.resolution, run.f_noise, run.ref,
        run.allow_true_state, run.torque_limit, run.divergence_limit,
        rec["x"], rec["u"], rec["f"], rec["qm"], rec["fm"], events, *_friction_args(run), user_step)
    _raise_status(status, t_fail, run)
    rec["events"] = events[: min(n_ev, max_events)].copy()
    return rec


def _friction_args(run: _Run) -> tuple:
    """(fpar, hold_row, Phi_s, Gam_s, Maug_s) of the compiled kernel; off without friction."""
    fr = run.friction
    if fr is None:
        return np.zeros(3), np.zeros(run.x0.size), run.Phi, run.Gam, run.Maug
    return (np.array([1.0, fr.coulomb, fr.static]), run.hold_row, run.Phi_stick, run.Gam_stick,
            run.Maug_stick)


# --- the Python engine: the same semantics, written plainly -----------------

def _run_python(run: _Run, controller, max_events: int) -> dict[str, np.ndarray]:
    g = run.grid
    n, N = run.x0.size, g.n_samples
    plant = PlantStepper(run)
    X, U, F, QM, FM = np.empty((N + 1, n)), np.empty(N), np.empty(N + 1), np.empty(N + 1), np.empty(N + 1)
    x = run.x0.copy()
    state = controller.initial_state(float(x[0]), float(run.ref[0]))
    m = np.empty(SignalLayout(n_joints=1).size)
    q_sensor = run.position_sensor.start(g.Ts, N + 1)
    f_sensor = run.force_sensor.start(g.Ts, N + 1)
    for kk in range(N + 1):
        t = kk * g.n_sub * g.h
        if not np.all(np.abs(x) <= run.divergence_limit):
            _raise_status(_kernel.DIVERGED, t, run)
        force = plant.force(x, kk)
        qm = q_sensor.measure(float(x[0]), kk)
        fm = f_sensor.measure(force, kk)
        X[kk], F[kk], QM[kk], FM[kk] = x, force, qm, fm
        if kk == N:
            break
        put_time(m, t)
        put_joint(m, 1, 0, qm, fm, run.ref[kk] if run.ref.size > 1 else run.ref[0])
        put_true_state(m, 1, 0, x, run.allow_true_state)
        u = float(np.clip(controller.step(state, m), -run.torque_limit, run.torque_limit))
        U[kk] = u
        x = plant.advance(x, u, kk)
    return {"x": X, "u": U, "f": F, "qm": QM, "fm": FM,
            "events": np.array(plant.events[:max_events], dtype=float).reshape(-1, 2)}
