"""What a run should come to rest at: the thesis' equilibria and the closed-loop ones.

* Chapter-5 impedance control: eqs. (5.5)-(5.6), ``x_inf = (K xr + k xc)/(K + k)``,
  ``F_inf = K (xr - x_inf)``.
* Observer-based laws: the stationary point of the linear closed loop (plant,
  observer (6.3), law (6.8)-(6.10)) from
  :func:`forcekit.analysis.observer_loop_equilibrium`.  It includes what the
  nominal values leave out: the contact (or external) force also acts on the arm
  through the contact's ``lever_arm``, deflects the servo, and the observer's model lacks that
  torque.  For observer-based impedance control the nominal (5.5)-(5.6) values,
  with ``K = (l1 + l3)/c``, are given beside it.

References
----------
Henriksson 2000, eqs. (5.5)-(5.6), (6.8)-(6.10); sec. 6.3 ("no integral action").
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import numpy as np

from .._core.errors import ParameterError
from ..control import impedance_equilibrium
from ..signals import Constant, Signal, Steps

if TYPE_CHECKING:
    from ..analysis import LoopEquilibrium
    from ._scenario import RunSpec

__all__ = ["predicted", "equilibrium_at", "is_observer_law", "NOMINAL_DIFFERS"]

NOMINAL_DIFFERS = (
    "eqs. (5.5)-(5.6) with K = (l1 + l3)/c assume the force does not act on the arm; here it "
    "does (through the contact's lever_arm), deflecting the servo, and the observer's model lacks that torque: the "
    "law has no integral action to remove the offset (sec. 6.3)")


def is_observer_law(controller: Any) -> bool:
    return bool(getattr(controller, "has_observer", False))


def _at(signal: Signal, t: float) -> float:
    return float(np.asarray(signal.value(np.array([float(t)])))[0])


def equilibrium_at(run: RunSpec, t: float, *, external_force: float | None = None,
                   law_time: float | None = None) -> LoopEquilibrium | None:
    """Stationary point of an observer-based run under the conditions it meets at time ``t``.

    Reference, surface and external force are held at their values at ``t``
    (``external_force`` overrides the latter).  An impedance law whose force term
    is switched on after ``law_time`` (default ``t``) is compliance control
    there.  The contact cell is chosen consistently: if the solution with
    contact lies off the surface, the free solution is returned.  None for
    chapter-5 laws, runs without a model, and loops without a rest point within
    the torque limit (e.g. direct force control off the surface).
    """
    ctrl = run.controller
    if run.model is None or not is_observer_law(ctrl):
        return None
    ctrl = ctrl.law_at(t if law_time is None else law_time)
    eq = _solve(run, ctrl, t, external_force)
    if eq is None or abs(eq.u) > ctrl.torque_limit:
        return None  # the torque it needs saturates: the linear loop's rest point is not reached
    if ctrl.stationary_form().holds_force:
        lo, hi = ctrl.position_limits
        if not lo <= eq.reference <= hi:
            return None  # the force loop would need r beyond its limits
    return eq


def _solve(run: RunSpec, ctrl, t: float, external_force: float | None) -> LoopEquilibrium | None:
    # forcekit.analysis (with CVXPY's and linprog's imports) loads when a prediction is
    # made, not when a scenario file is read
    from ..analysis import observer_loop_equilibrium

    reference = _at(run.reference, t)
    xc = _at(run.surface, t)
    fext = _at(run.external_force, t) if external_force is None else float(external_force)
    contact = run.contact
    lever_arm = contact.lever_arm if contact is not None else 0.0
    try:
        if contact is not None and math.isfinite(xc):
            eq = observer_loop_equilibrium(run.model, ctrl, reference=reference, lever_arm=lever_arm,
                                           k=contact.k, xc=xc, external_force=fext)
            if eq.in_contact:
                return eq
        if ctrl.stationary_form().holds_force:
            return None
        eq = observer_loop_equilibrium(run.model, ctrl, reference=reference, lever_arm=lever_arm,
                                       external_force=fext)
        if contact is not None and math.isfinite(xc) and eq.x[2] > xc:
            return None  # neither cell holds a rest point
        return eq
    except ParameterError:
        return None


def _nominal(run: RunSpec, reference: float, xc: float, fext: float) -> dict[str, float] | None:
    """(5.5)-(5.6) for observer-based impedance control, with K = (l1 + l3)/c.

    Generalised to an external force F_e on the arm: the law balances
    K (xr - x) = F_e + k max(x - xc, 0).
    """
    ctrl = run.controller
    c = ctrl.designed_gains().get("c", 0.0)
    if c <= 0:
        return None
    K = ctrl.feedback.servo_stiffness / c
    x = reference - fext / K
    if run.contact is not None and math.isfinite(xc) and x > xc:
        if fext == 0.0:
            x, _ = impedance_equilibrium(K, run.contact.k, reference, xc)
        else:
            x = (K * reference + run.contact.k * xc - fext) / (K + run.contact.k)
    return {"x_inf": float(x) + 0.0, "F_inf": float(K * (reference - x)) + 0.0}  # no -0.0


def _change_times(*signals: Signal) -> tuple[float, ...] | None:
    """Times at which piecewise-constant signals change; None if one is not piecewise constant."""
    times: set[float] = set()
    for s in signals:
        if isinstance(s, Steps):
            times.update(s.times)
        elif not isinstance(s, Constant):
            return None
    return tuple(sorted(times))


def predicted(run: RunSpec) -> dict[str, Any] | None:
    """The equilibrium a run should end at, or None when there is none to predict.

    Chapter-5 impedance control against a constant surface with a constant
    reference: ``{"x_inf", "F_inf"}`` of eqs. (5.5)-(5.6).

    Observer-based laws with a constant surface and a constant or stepped
    reference and external force: ``x_inf`` (arm position, rad) and ``F_inf``
    (force, N) of the closed-loop stationary point under the final conditions;
    ``r_inf`` (the inner loop's position reference) for direct force control;
    ``nominal`` = (5.5)-(5.6) for impedance control, with the reason it differs;
    and, when a signal steps, ``levels``: the stationary point of every interval.
    """
    ctrl = run.controller
    if run.controller_type == "impedance":
        if (run.contact is None or not isinstance(run.surface, Constant)
                or not isinstance(run.reference, Constant)):
            return None
        x_inf, F_inf = impedance_equilibrium(ctrl.K, run.contact.k, run.reference.level, run.surface.level)
        return {"x_inf": x_inf, "F_inf": F_inf}
    if not is_observer_law(ctrl) or not isinstance(run.surface, Constant):
        return None
    changes = _change_times(run.reference, run.external_force)
    if changes is None:
        return None
    starts = (0.0, *changes)
    levels = []
    ends = (*changes, run.duration)
    for t, end in zip(starts, ends):
        eq = equilibrium_at(run, t, law_time=end)
        if eq is None:
            return None
        entry: dict[str, Any] = {"from": t, "reference": _at(run.reference, t),
                                 "external_force": _at(run.external_force, t),
                                 "x_inf": float(eq.x[2]) + 0.0, "F_inf": float(eq.force) + 0.0}
        if ctrl.stationary_form().holds_force:
            entry["r_inf"] = float(eq.reference) + 0.0
        nominal = _nominal(run, entry["reference"], run.surface.level, entry["external_force"])
        if nominal is not None and ctrl.switch_time <= end:  # the force term is on by then
            entry["nominal"] = nominal
        levels.append(entry)
    final = levels[-1]
    out: dict[str, Any] = {"x_inf": final["x_inf"], "F_inf": final["F_inf"]}
    if "r_inf" in final:
        out["r_inf"] = final["r_inf"]
    if "nominal" in final and final["nominal"]["F_inf"] != 0.0:
        out["nominal"] = {**final["nominal"], "differs_because": NOMINAL_DIFFERS}
    if len(levels) > 1:
        out["levels"] = levels
    return out
