"""Set-up paid once: a compiled plan (world + controller + grid) that repeated runs reuse.

:func:`plan` validates and prepares a run (the step matrices, the sampled signals,
the packed controller parameters, the kernel's argument list and its resolved
compiled overload) and returns a :class:`Plan` whose :meth:`Plan.run` costs little
more than the compiled loop.  :func:`simulate` keeps the plans of its recent
calls in a small bounded cache, keyed by the identity of the frozen values it
was given (world, controller, reference signal) and the value of the numbers, so
a repeated call skips the set-up and a changed input never meets a stale plan.

Only inputs whose results are fixed by immutable values are cached: the built-in
plant, contact, friction, sensors (seeded) and signals, and a built-in law whose
fields are numbers, strings or read-only arrays.  Anything else (a python
callable, a custom sensor, a law of one's own) is prepared afresh on every call.

References
----------
Numba's dispatcher (``Dispatcher.overloads``, ``CompileResult.entry_point``):
resolving the argument types once per plan instead of once per call.
"""

from __future__ import annotations

import dataclasses
import math
import threading
from collections import OrderedDict
from typing import Any

import numpy as np

from .._core.errors import ParameterError
from ..control import kernel_entry
from ..control.kernels import kernel_arguments
from ..models import ContactSpring, ForceSensor, JointFriction, PositionSensor, TwoMassJoint
from ..signals import Constant, Sinusoid, Steps
from . import _kernel
from ._result import SimulationResult
from ._world import World

__all__ = ["Plan", "plan", "cached_plan", "clear_plan_cache"]

# plans kept by simulate(); each holds arrays of at most _MAX_PLAN_BYTES
_CACHE_SIZE = 32
_MAX_PLAN_BYTES = 1 << 20
_PURE_SIGNALS = (Constant, Steps, Sinusoid)   # values fixed by their frozen fields
_SCALARS = (float, int, bool, str, type(None))


class Plan:
    """A prepared compiled run: :meth:`run` returns what ``simulate(...)`` returns, bit for bit.

    Build it with :func:`plan`; it keeps the World, the controller and the run's
    options it was built from (all immutable), so it may be run any number of times.
    """

    __slots__ = ("world", "controller", "run_data", "_args", "_entry", "_t", "_ref", "_surface",
                 "_cs0", "_plant_meta", "nbytes")

    def __init__(self, world: World, controller, run_data) -> None:
        from ._simulator import _friction_args   # the run's arrays, as the plain engine passes them

        self.world, self.controller, self.run_data = world, controller, run_data
        g = run_data.grid
        kind, user_step = kernel_arguments(controller)
        c = run_data.contact
        self._cs0 = np.array(controller.initial_state(float(run_data.x0[0]), float(run_data.ref[0])))
        N = g.n_samples
        # the kernel's arguments in order; None marks the per-call ones (x0, cs, records, events)
        self._args = [
            run_data.Phi, run_data.Gam, run_data.Maug, None, g.h, g.n_sub, N,
            np.array([c.k, c.damping, c.lever_arm]), np.require(run_data.xc, requirements="W"),
            np.require(run_data.xcd, requirements="W"), run_data.fext,
            kind, controller.parameters(), None,
            run_data.position_sensor.harmonics_array(), run_data.position_sensor.resolution,
            run_data.q_noise, run_data.force_sensor.pole(g.Ts), run_data.force_sensor.resolution,
            run_data.f_noise, run_data.ref, run_data.allow_true_state, run_data.torque_limit,
            run_data.divergence_limit, None, None, None, None, None, None,
            *_friction_args(run_data), user_step]
        self._entry = None
        t = g.t_samples
        xc_s = run_data.xc if run_data.xc.size == 1 else run_data.xc[:: g.n_sub]
        self._t = _read_only(t)
        self._ref = _read_only(np.broadcast_to(run_data.ref, t.shape))
        self._surface = _read_only(np.broadcast_to(xc_s, t.shape))
        conversion = run_data.plant_conversion
        self._plant_meta = None if conversion is None else conversion.summary()
        self.nbytes = sum(a.nbytes for a in self._args if isinstance(a, np.ndarray)) + 3 * self._t.nbytes

    def run(self, *, max_events: int = 10_000, meta: dict[str, Any] | None = None) -> SimulationResult:
        """One compiled run of the plan (the result of :func:`simulate` with the same inputs)."""
        from ._simulator import _raise_status

        rd = self.run_data
        g = rd.grid
        n, N = rd.x0.size, g.n_samples
        x, u_all = np.empty((N + 1, n)), np.empty(N + 1)
        f, qm, fm = np.empty(N + 1), np.empty(N + 1), np.empty(N + 1)
        events = np.empty((max_events, 2))
        args = list(self._args)   # a copy per call: a plan may run in several threads at once
        args[3], args[13] = rd.x0.copy(), self._cs0.copy()
        args[24], args[25], args[26], args[27], args[28], args[29] = x, u_all[:N], f, qm, fm, events
        if self._entry is None:
            out = _kernel.run_core(*args)
            self._entry = _resolved_overload(_kernel.run_core, args)
        else:
            out = self._entry(*args)
        status, n_ev, t_fail, _ = out
        _raise_status(status, t_fail, rd)
        u_all[N] = np.nan
        plant = {} if self._plant_meta is None else {"plant": self._plant_meta}
        return SimulationResult._owned(
            t=self._t, x=x, u=u_all, force=f, position_measured=qm, force_measured=fm,
            reference=self._ref, surface=self._surface, events=events[: min(n_ev, max_events)].copy(),
            Ts=g.Ts, meta={**plant, **(meta or {})})


def _read_only(a: np.ndarray) -> np.ndarray:
    out = np.array(a, dtype=float)
    out.setflags(write=False)
    return out


def _resolved_overload(dispatcher, args):
    """The compiled overload the dispatcher chose for these argument types (None: keep dispatching)."""
    try:
        sig = tuple(dispatcher.typeof_pyval(a) for a in args)
        return dispatcher.overloads[sig].entry_point
    except Exception:   # numba's internals: any surprise falls back to the dispatcher
        return None


def plan(world: World, controller, *, duration: float, reference=0.0, torque_limit: float = math.inf,
         divergence_limit: float = 1e6, allow_true_state: bool | None = None) -> Plan:
    """A :class:`Plan` of ``simulate(world, controller, ...)`` on the compiled engine, prepared once.

    Parameters are those of :func:`simulate` (a :class:`World`, a law with a registered
    kernel and the built-in sensors).  ``plan(...).run()`` equals ``simulate(...)`` bit for
    bit; a study that runs the same inputs many times builds the plan once.

    Raises
    ------
    ParameterError
        As :func:`simulate` for the compiled engine.
    """
    from ._simulator import check_compiled, prepare

    if not isinstance(world, World):
        raise ParameterError(f"world = {type(world).__name__}: expected a World")
    run_data = prepare(world, getattr(controller, "Ts", None), duration=duration,
                       uses_true_state=bool(getattr(controller, "uses_true_state", False)),
                       reference=reference, torque_limit=torque_limit,
                       divergence_limit=divergence_limit, allow_true_state=allow_true_state)
    check_compiled(controller, run_data)
    return Plan(world, controller, run_data)


# --- the cache of simulate() ---------------------------------------------------

_PLANS: OrderedDict[tuple, tuple[tuple, Plan]] = OrderedDict()
_LOCK = threading.Lock()   # runs may come from several threads (studies, the runtime)


def clear_plan_cache() -> None:
    """Forget every cached plan (and the step matrices)."""
    from ._plan import _step_matrices

    with _LOCK:
        _PLANS.clear()
    _step_matrices.cache_clear()


def _number_key(x):
    """A key that tells apart what == does not: the type, and -0.0 from 0.0."""
    if type(x) is float:
        return (float, x, math.copysign(1.0, x))
    return (type(x), x)


def cached_plan(world: World, controller, duration, reference, torque_limit, divergence_limit,
                allow_true_state) -> Plan | None:
    """The cached plan of these inputs, built and kept if they are cacheable; None if they are not."""
    try:
        key = (id(world), id(controller), _option_key(reference), _number_key(duration),
               _number_key(torque_limit), _number_key(divergence_limit), _number_key(allow_true_state))
    except _Uncacheable:
        return None
    with _LOCK:
        hit = _PLANS.get(key)
        if hit is not None:
            held, found = hit
            if held[0] is world and held[1] is controller and (
                    held[2] is reference or type(reference) in _SCALARS):
                _PLANS.move_to_end(key)
                return found
    if not (_cacheable_world(world) and _cacheable_law(controller)):
        return None
    built = plan(world, controller, duration=duration, reference=reference, torque_limit=torque_limit,
                 divergence_limit=divergence_limit, allow_true_state=allow_true_state)
    if built.nbytes <= _MAX_PLAN_BYTES:
        # the key's objects are held so that their ids cannot be reused while the entry lives
        with _LOCK:
            _PLANS[key] = ((world, controller, reference), built)
            while len(_PLANS) > _CACHE_SIZE:
                _PLANS.popitem(last=False)
    return built


class _Uncacheable(Exception):
    pass


def _option_key(value):
    if type(value) in _SCALARS:
        return _number_key(value)
    if type(value) in _PURE_SIGNALS:
        return (type(value), id(value))
    raise _Uncacheable


def _cacheable_world(world: World) -> bool:
    """Whether the run of this World is fixed by its (immutable) fields."""
    if type(world.joint) is not TwoMassJoint:
        return False
    if world.contact is not None and type(world.contact) is not ContactSpring:
        return False
    if world.friction is not None and type(world.friction) is not JointFriction:
        return False
    if type(world.surface) not in _PURE_SIGNALS or type(world.external_force) not in _PURE_SIGNALS:
        return False
    for sensor, kind in ((world.position_sensor, PositionSensor), (world.force_sensor, ForceSensor)):
        # unseeded noise differs from run to run
        if type(sensor) is not kind or (sensor.noise_std and type(sensor.seed) is not int):
            return False
    return True


def _cacheable_law(controller) -> bool:
    """A frozen dataclass of numbers, strings and read-only arrays (nested one level)."""
    entry = kernel_entry(controller)
    return entry is not None and entry.builtin and _frozen_value(controller, depth=2)


def _frozen_value(obj, depth: int) -> bool:
    if type(obj) in _SCALARS:
        return True
    if isinstance(obj, np.ndarray):
        return not obj.flags.writeable and obj.dtype != object
    if isinstance(obj, tuple):
        return all(_frozen_value(x, depth) for x in obj)
    if depth > 0 and dataclasses.is_dataclass(obj) and not isinstance(obj, type) \
            and obj.__dataclass_params__.frozen:
        return all(_frozen_value(getattr(obj, f.name), depth - 1) for f in dataclasses.fields(obj))
    return False
