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
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Literal, Union

import numpy as np

from .._core import validate as v
from .._core.errors import DivergenceError, ParameterError
from ..control._controller import Controller
from ..control import SignalLayout, put_joint, put_time, put_true_state
from ..models._contact import ContactSpring
from ..models._friction import JointFriction
from ..models._lti_plant import PlantConversion, as_plant
from ..models._sensors import ForceSensor, PositionSensor, SensorModel
from ..signals import Signal, as_signal, describe
from . import _kernel
from .._core.budget import check_run_size
from ._plan import Grid, augmented, discretise, friction_modes, mode_matrices, sample_count, substeps
from ._result import SimulationResult
from ._stepper import PlantStepper

__all__ = ["simulate", "Engine"]

Engine = Literal["compiled", "python"]
# a number, a Signal, samples (t, values) or a function f(t) -> float (see signals.as_signal)
SignalLike = Union[float, Signal, tuple, Callable[[float], float]]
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


def prepare(model, controller, *, duration, reference=0.0, contact=None, surface=math.inf,
            x0=None, position_sensor=None, force_sensor=None, external_force=0.0, dt=None,
            torque_limit=math.inf, divergence_limit=1e6, allow_true_state=None,
            friction=None) -> _Run:
    Ts = getattr(controller, "Ts", None)
    n_sub, h = substeps(Ts, dt)
    grid = Grid(Ts=float(Ts), h=h, n_sub=n_sub, n_samples=sample_count(duration, Ts))
    check_run_size(duration, grid.Ts, grid.n_samples + 1, bytes_per_sample=_BYTES_PER_SAMPLE,
                   n_steps=grid.n_samples * n_sub + 1, bytes_per_step=_BYTES_PER_STEP)
    if contact is not None and not isinstance(contact, ContactSpring):
        raise ParameterError(f"contact = {contact!r}: expected a ContactSpring or None")
    contact_used = contact if contact is not None else _NO_CONTACT
    surface = as_signal("surface", surface if contact is not None else math.inf)
    model, conversion = as_plant(model)
    A, B, B_load = np.asarray(model.A), np.asarray(model.B), np.asarray(model.B_load)
    n = A.shape[0]
    x0 = np.zeros(n) if x0 is None else np.array(x0, dtype=float).reshape(-1)
    if x0.shape != (n,) or not np.all(np.isfinite(x0)):
        raise ParameterError(f"x0 = {describe(x0)}: expected {n} finite initial states")
    Am, E = mode_matrices(A, B, B_load, contact_used.k, contact_used.damping, contact_used.lever_arm)
    stick, hold_row = None, None
    if friction is not None:
        if not isinstance(friction, JointFriction):
            raise ParameterError(f"friction = {friction!r}: expected a JointFriction or None")
        Am, Ms, hold_row = friction_modes(Am, E, friction.viscous)
        stick = (*discretise(Ms, h, n), Ms)
    Maug = augmented(Am, E)
    Phi, Gam = discretise(Maug, h, n)
    t_int, t_smp = grid.t_internal, grid.t_samples
    xc = _sampled(surface, t_int, "surface")
    xcd = _sampled(surface, t_int, "surface", deriv=True)
    if not np.all(np.isfinite(xcd)):
        raise ParameterError("surface: expected a finite surface velocity")
    ref = _sampled(as_signal("reference", reference), t_smp, "reference")
    if not np.all(np.isfinite(ref)):
        raise ParameterError(f"reference = {describe(reference)}: expected finite values")
    fext = _sampled(as_signal("external_force", external_force), t_int, "external_force")
    if contact is None and np.any(fext != 0):
        raise ParameterError(
            "external_force is given but contact = None: expected contact=ContactSpring(lever_arm=...) "
            "to say how the force reaches the arm (surface may stay at inf)")
    position_sensor = position_sensor or PositionSensor()
    force_sensor = force_sensor or ForceSensor()
    for name, sensor in (("position_sensor", position_sensor), ("force_sensor", force_sensor)):
        if not isinstance(sensor, SensorModel):
            raise ParameterError(f"{name} = {sensor!r}: expected a sensor model (with start(Ts, n))")
    needs_truth = bool(getattr(controller, "uses_true_state", False))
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


def simulate(model, controller, *, duration: float, reference: SignalLike = 0.0,
             contact: ContactSpring | None = None, surface: SignalLike = math.inf,
             x0=None, position_sensor: PositionSensor | None = None,
             force_sensor: ForceSensor | None = None, external_force: SignalLike = 0.0,
             dt: float | None = None, torque_limit: float = math.inf,
             divergence_limit: float = 1e6, allow_true_state: bool | None = None,
             engine: Engine = "compiled", max_events: int = 10_000,
             meta: dict[str, Any] | None = None,
             friction: JointFriction | None = None) -> SimulationResult:
    """Simulate a joint model under a discrete controller, with contact.

    Parameters
    ----------
    model : TwoMassJoint, control.StateSpace or control.TransferFunction
        The plant: any object with ``A``, ``B``, ``B_load`` (states [motor pos,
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
    contact : ContactSpring, optional
        The surface model; None for free motion.  Its force pushes the arm back
        through ``contact.lever_arm``; ``ContactSpring.measuring_only(k)`` is the
        analysis model of (5.8)-(5.9), whose force only the controller sees.
    surface : float, Signal, (t, values) or callable
        Surface position xc (rad), possibly time-varying (held over each internal
        step); the same forms as ``reference``.
    x0 : array_like, optional
        Initial plant state (default at rest at 0).
    position_sensor, force_sensor : SensorModel, optional
        Sensor models (default ideal): :class:`PositionSensor`, :class:`ForceSensor`,
        or, with ``engine='python'``, any object with ``start(Ts, n_samples)``.
    external_force : float, Signal, (t, values) or callable
        A force on the end effector (N), positive like the contact force (pushing
        against +x), e.g. a hand pushing the arm. It acts through
        ``contact.lever_arm`` and the force sensor measures it with the contact
        force; without a surface pass ``contact=ContactSpring(lever_arm=...)``
        and leave ``surface`` at inf.
    dt : float, optional
        Internal step (s); Ts must be a whole multiple of it. Default Ts.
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
    friction : JointFriction, optional
        Coulomb friction with stiction on the motor (sec. 7.2), stick-slip
        switches located inside the steps (both engines).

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
    run = prepare(model, controller, duration=duration, reference=reference, contact=contact,
                  surface=surface, x0=x0, position_sensor=position_sensor,
                  force_sensor=force_sensor, external_force=external_force, dt=dt,
                  torque_limit=torque_limit, divergence_limit=divergence_limit,
                  allow_true_state=allow_true_state, friction=friction)
    if engine == "compiled":
        if not isinstance(controller, Controller):
            raise ParameterError(
                f"controller = {type(controller).__name__}: the compiled engine takes built-in "
                "controllers; use engine='python' for your own"
            )
        custom = [n for n, s in (("position_sensor", run.position_sensor), ("force_sensor", run.force_sensor))
                  if type(s) not in (PositionSensor, ForceSensor)]
        if custom:
            raise ParameterError(
                f"{custom[0]}: the compiled engine takes the built-in sensor models; "
                "use engine='python' for your own")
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
    c = run.contact
    status, n_ev, t_fail, _ = _kernel.run_core(
        run.Phi, run.Gam, run.Maug, run.x0.copy(), g.h, g.n_sub, N,
        np.array([c.k, c.damping, c.lever_arm]), run.xc, run.xcd, run.fext,
        controller.kind, controller.parameters(), cs,
        run.position_sensor.harmonics_array(), run.position_sensor.resolution, run.q_noise,
        run.force_sensor.pole(g.Ts), run.force_sensor.resolution, run.f_noise, run.ref,
        run.allow_true_state, run.torque_limit, run.divergence_limit,
        rec["x"], rec["u"], rec["f"], rec["qm"], rec["fm"], events, *_friction_args(run))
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
