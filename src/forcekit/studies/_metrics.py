"""Named scalars computed from a run, for the checks of a scenario.

Each metric is a small function ``compute(run, result, after, **options) -> float``
with ``run`` the :class:`RunSpec` (controller, reference, surface, contact,
external force), ``result`` its :class:`SimulationResult`, ``after`` the start
of a time window (s) for windowed metrics, and the options a check may give:
``at`` (a time, s), ``step`` (an interval index of a stepped reference) and
``other`` (a second run and its result, ``(run, result)``).  They only read the
signals, so they work on any SimulationResult-like value.

References
----------
Henriksson 2000, eqs. (5.5)-(5.6) (equilibrium), (6.8)-(6.10) (observer-based
laws), Figs 6.4-6.9 (push, release and force steps).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from ..control import impedance_equilibrium
from ._predictions import equilibrium_at, is_observer_law

if TYPE_CHECKING:
    from ..simulation import SimulationResult
    from ._scenario import RunSpec

__all__ = ["Metric", "METRICS", "reference_intervals"]


@dataclass(frozen=True)
class Metric:
    """A named scalar computed from a run: ``compute(run_spec, result, after, **options) -> float``.

    ``needs_after``: the check must give ``after`` (s). ``needs_at``: it must give
    ``at`` (s). ``needs_other``: it must name a second run, ``other``.
    ``takes_step``: it may give ``step`` (an interval index). ``suits(run_spec)``
    returns None if the metric applies to the run, else the reason it does not.
    ``unit``: of the value: ``"rad"``, ``"N"``, ... ; ``"fraction"`` for a relative
    value (shown as a percentage), ``""`` for a pure number.
    """

    compute: Callable[..., float]
    description: str
    needs_after: bool = False
    suits: Callable[[RunSpec], str | None] = lambda run: None
    needs_at: bool = False
    needs_other: bool = False
    takes_step: bool = False
    unit: str = ""

    def evaluate(self, run: RunSpec, result: SimulationResult, *, after: float | None = None,
                 at: float | None = None, step: int | None = None,
                 other: tuple[RunSpec, SimulationResult] | None = None) -> float:
        """``compute`` with the options this metric takes."""
        options: dict[str, Any] = {}
        if self.needs_at:
            options["at"] = at
        if self.takes_step:
            options["step"] = step
        if self.needs_other:
            options["other"] = other
        return float(self.compute(run, result, after, **options))


# --- helpers ------------------------------------------------------------------

def _window(result: SimulationResult, after: float) -> np.ndarray:
    return result.t >= after - 1e-9 * max(1.0, after)


def _index_at(result: SimulationResult, at: float) -> int:
    """The last sample at or before ``at`` (to within rounding of the time grid)."""
    i = int(np.searchsorted(result.t, at + 1e-9 * max(1.0, abs(at)), side="right")) - 1
    return min(max(i, 0), result.t.size - 1)


def _relative(value: float, expected: float) -> float:
    """|value - expected| / |expected|; the absolute difference when expected = 0."""
    diff = abs(value - expected)
    return diff / abs(expected) if expected != 0 else diff


def reference_intervals(result: SimulationResult) -> list[tuple[np.ndarray, float, float]]:
    """Intervals of constant reference: ``(sample indices, level, previous level)``.

    The previous level of the first interval is the controlled quantity (the
    force) at the first sample: the step the run starts with.
    """
    ref = np.asarray(result.reference, float)
    starts = [0, *(np.nonzero(np.diff(ref) != 0)[0] + 1).tolist()]
    ends = [*starts[1:], ref.size]
    out = []
    for j, (a, b) in enumerate(zip(starts, ends)):
        previous = float(result.force[0]) if j == 0 else float(ref[starts[j - 1]])
        out.append((np.arange(a, b), float(ref[a]), previous))
    return out


def _selected(intervals: list, step: int | None) -> list:
    if step is None:
        return intervals
    if not 0 <= step < len(intervals):
        return []
    return [intervals[step]]


# --- values -------------------------------------------------------------------

def _final(name: str) -> Callable[..., float]:
    def final_value(run: RunSpec, result: SimulationResult, after: float | None) -> float:
        return result.final()[name]
    final_value.__name__ = f"final_{name}"
    final_value.__doc__ = f"{name} at the end of the run."
    return final_value


def x3_at(run: RunSpec, result: SimulationResult, after: float | None, *, at: float) -> float:
    """Arm position x3 (rad) at the last sample at or before ``at``."""
    return float(result.x[_index_at(result, at), 2])


def force_at(run: RunSpec, result: SimulationResult, after: float | None, *, at: float) -> float:
    """Force on the end effector (N) at the last sample at or before ``at``."""
    return float(result.force[_index_at(result, at)])


def u_at(run: RunSpec, result: SimulationResult, after: float | None, *, at: float) -> float:
    """Torque command (Nm) held from the last sample at or before ``at``."""
    i = min(_index_at(result, at), result.t.size - 2)
    return float(result.u[i])


def peak_velocity(run: RunSpec, result: SimulationResult, after: float | None) -> float:
    """Largest |x2| (rad/s): the peak motor velocity of the run."""
    return float(np.nanmax(np.abs(result.x[:, 1])))


def return_error(run: RunSpec, result: SimulationResult, after: float | None) -> float:
    """|x3(end) - x3(0)| (rad): how far from its start the arm ends (e.g. after a release)."""
    return float(abs(result.x[-1, 2] - result.x[0, 2]))


def torque_headroom(run: RunSpec, result: SimulationResult, after: float | None) -> float:
    """torque_limit - max |u| (Nm): <= 0 iff the torque reached its limit during the run."""
    return float(run.controller.torque_limit - np.nanmax(np.abs(result.u)))


def force_scaling(run: RunSpec, result: SimulationResult, after: float | None) -> float:
    """The force scaling c (Nm/N) of observer-based impedance control, eq. (6.8)."""
    return float(run.controller.c)


# --- against the model --------------------------------------------------------

def _predicted_value(key: str) -> Callable[..., float]:
    final_key = {"x_inf": "x3", "F_inf": "force"}[key]

    def error(run: RunSpec, result: SimulationResult, after: float | None) -> float:
        return _relative(result.final()[final_key], run.predicted()[key])
    error.__name__ = f"final_{final_key}_vs_predicted"
    error.__doc__ = (f"|{final_key}(end) - {key}| / |{key}|, {key} the run's predicted stationary "
                     "point (closed-loop model for observer-based laws, (5.5)-(5.6) for impedance).")
    return error


def max_force_error_after(run: RunSpec, result: SimulationResult, after: float | None) -> float:
    """max over t >= after of |F - F_ref| / |F_ref| (true force, the run's force reference).

    Samples where F_ref = 0 are left out; NaN if none remain.
    """
    f_ref = run.reference.value(result.t)
    keep = _window(result, after) & (f_ref != 0)
    if not keep.any():
        return math.nan
    return float(np.max(np.abs(result.force[keep] - f_ref[keep]) / np.abs(f_ref[keep])))


def max_quasi_static_force_error_after(run: RunSpec, result: SimulationResult,
                                       after: float | None) -> float:
    """max over t >= after of |F - F_qs| / F_qs, F_qs the equilibrium force of eqs.
    (5.5)-(5.6) at the reference xr(t) and surface xc(t) of the run.

    Samples where F_qs = 0 (reference short of the surface) are left out; NaN if
    none remain.
    """
    _, f_qs = impedance_equilibrium(run.controller.K, run.contact.k,
                                    run.reference.value(result.t), run.surface.value(result.t))
    keep = _window(result, after) & (np.asarray(f_qs) > 0)
    if not keep.any():
        return math.nan
    return float(np.max(np.abs(result.force[keep] - f_qs[keep]) / f_qs[keep]))


def _deflections(run: RunSpec, at: float) -> tuple[float, float] | None:
    """(x3 at rest without the external force, x3 at rest with the force at ``at``)."""
    free = equilibrium_at(run, at, external_force=0.0)
    loaded = equilibrium_at(run, at)
    if free is None or loaded is None:
        return None
    return float(free.x[2]), float(loaded.x[2])


def deflection_at(run: RunSpec, result: SimulationResult, after: float | None, *, at: float) -> float:
    """x3(at) minus the stationary x3 without external force (rad): how far a push moved the arm."""
    rest = _deflections(run, at)
    return math.nan if rest is None else float(result.x[_index_at(result, at), 2] - rest[0])


def deflection_error_at(run: RunSpec, result: SimulationResult, after: float | None, *,
                        at: float) -> float:
    """|d(at) - d_static| / |d_static|: the deflection by the external force at ``at``
    against the static gain of the closed-loop model (observer_loop_equilibrium)."""
    rest = _deflections(run, at)
    if rest is None:
        return math.nan
    measured = float(result.x[_index_at(result, at), 2] - rest[0])
    return _relative(measured, rest[1] - rest[0])


def deflection_ratio_at(run: RunSpec, result: SimulationResult, after: float | None, *, at: float,
                        other: tuple[RunSpec, SimulationResult]) -> float:
    """|deflection of this run at ``at``| / |deflection of the other run at ``at``|.

    Below 1: this run yields less to the same push than the other.
    """
    mine = deflection_at(run, result, after, at=at)
    theirs = deflection_at(other[0], other[1], after, at=at)
    return abs(mine) / abs(theirs) if theirs != 0 else math.nan


def step_settling_error(run: RunSpec, result: SimulationResult, after: float | None, *,
                        step: int | None = None) -> float:
    """Worst |F(end) - F_ref| / |F_ref| over the intervals of a stepped force reference.

    F(end) is the true force at the last sample before the next step (or the end
    of the run); with ``step`` only that interval (0 = the start).  Where F_ref = 0
    the error is relative to the size of the step.
    """
    worst = -math.inf
    for idx, level, previous in _selected(reference_intervals(result), step):
        scale = abs(level) if level != 0 else abs(level - previous)
        diff = abs(float(result.force[idx[-1]]) - level)
        worst = max(worst, diff / scale if scale > 0 else diff)
    return worst if math.isfinite(worst) else math.nan


def step_overshoot(run: RunSpec, result: SimulationResult, after: float | None, *,
                   step: int | None = None) -> float:
    """Worst overshoot of the force over the steps of its reference, per unit step size.

    For a step from ``a`` to ``b``: max(0, max over the interval of (F - b) sign(b - a))
    / |b - a|; the first interval steps from the force at the start.  With
    ``step`` only that interval.
    """
    worst = -math.inf
    for idx, level, previous in _selected(reference_intervals(result), step):
        size = level - previous
        if size == 0:
            worst = max(worst, 0.0)
            continue
        excess = float(np.max((result.force[idx] - level) * math.copysign(1.0, size)))
        worst = max(worst, max(excess, 0.0) / abs(size))
    return worst if math.isfinite(worst) else math.nan


def position_limit_headroom(run: RunSpec, result: SimulationResult, after: float | None) -> float:
    """Distance (rad) the inner-loop position reference r kept from its nearer limit;
    <= 0 iff r reached a limit (observer-based direct force control, eq. (6.10))."""
    from ..simulation import replay

    states, _ = replay(run.controller, result)
    r = run.controller.state_view(states).position_reference  # the r used at each step
    lo, hi = run.controller.position_limits
    room = []
    if math.isfinite(hi):
        room.append(hi - float(np.max(r)))
    if math.isfinite(lo):
        room.append(float(np.min(r)) - lo)
    return min(room) if room else math.inf


# --- which runs a metric suits --------------------------------------------------

def _is_force_law(run: RunSpec) -> str | None:
    if run.controller.reference_unit != "N":
        return f"needs a run whose reference is a force (run {run.label!r} is {run.controller_type!r})"
    return None


def _is_impedance_in_contact(run: RunSpec) -> str | None:
    if run.controller_type != "impedance" or run.contact is None:
        return f"needs an impedance run with a [contact] (run {run.label!r} is {run.controller_type!r})"
    return None


def _has_prediction(run: RunSpec) -> str | None:
    p = run.predicted()
    if not p or "x_inf" not in p:
        return (f"needs a run with a predicted stationary point (run {run.label!r}: a constant "
                "surface and constant or stepped reference and external force)")
    return None


def _is_observer(run: RunSpec) -> str | None:
    if not is_observer_law(run.controller):
        return f"needs an observer-based run (run {run.label!r} is {run.controller_type!r})"
    return None


def _is_observer_impedance(run: RunSpec) -> str | None:
    if "c" not in run.controller.designed_gains():
        return f"needs an observer-impedance run (run {run.label!r} is {run.controller_type!r})"
    return None


def _has_torque_limit(run: RunSpec) -> str | None:
    if not math.isfinite(getattr(run.controller, "torque_limit", math.inf)):
        return f"needs a controller with a finite torque_limit (run {run.label!r})"
    return None


def _has_position_limits(run: RunSpec) -> str | None:
    ctrl = run.controller
    if not (is_observer_law(ctrl) and ctrl.reference_unit == "N") or not any(
            math.isfinite(x) for x in ctrl.position_limits):
        return f"needs an observer-direct-force run with finite position_limits (run {run.label!r})"
    return None


def _first_line(f: Callable) -> str:
    return (f.__doc__ or f.__name__).strip().split("\n\n")[0].replace("\n", " ")


def _metric(f: Callable, **kw) -> Metric:
    return Metric(f, _first_line(f), **kw)


_FINAL_UNITS = {"x1": "rad", "x2": "rad/s", "x3": "rad", "x4": "rad/s", "force": "N"}

METRICS: dict[str, Metric] = {
    **{f"final.{n}": Metric(_final(n), f"{n} at the end of the run", unit=u)
       for n, u in _FINAL_UNITS.items()},
    "max_force_error_after": Metric(max_force_error_after, max_force_error_after.__doc__,
                                    needs_after=True, suits=_is_force_law, unit="fraction"),
    "max_quasi_static_force_error_after": Metric(
        max_quasi_static_force_error_after, max_quasi_static_force_error_after.__doc__,
        needs_after=True, suits=_is_impedance_in_contact, unit="fraction"),
    "final.x3_vs_predicted": _metric(_predicted_value("x_inf"), suits=_has_prediction, unit="fraction"),
    "final.force_vs_predicted": _metric(_predicted_value("F_inf"), suits=_has_prediction,
                                        unit="fraction"),
    "x3_at": _metric(x3_at, needs_at=True, unit="rad"),
    "force_at": _metric(force_at, needs_at=True, unit="N"),
    "u_at": _metric(u_at, needs_at=True, unit="Nm"),
    "peak_velocity": _metric(peak_velocity, unit="rad/s"),
    "return_error": _metric(return_error, unit="rad"),
    "deflection_at": _metric(deflection_at, needs_at=True, suits=_is_observer, unit="rad"),
    "deflection_error_at": _metric(deflection_error_at, needs_at=True, suits=_is_observer,
                                   unit="fraction"),
    "deflection_ratio_at": _metric(deflection_ratio_at, needs_at=True, needs_other=True,
                                   suits=_is_observer),
    "step_settling_error": _metric(step_settling_error, takes_step=True, suits=_is_force_law,
                                   unit="fraction"),
    "step_overshoot": _metric(step_overshoot, takes_step=True, suits=_is_force_law, unit="fraction"),
    "torque_headroom": _metric(torque_headroom, suits=_has_torque_limit, unit="Nm"),
    "position_limit_headroom": _metric(position_limit_headroom, suits=_has_position_limits, unit="rad"),
    "design.c": _metric(force_scaling, suits=_is_observer_impedance, unit="Nm/N"),
}
