"""Controllers of a scenario file: the chapter-5 laws and the observer-based laws.

Chapter-5 laws (``impedance``, ``compliance``, ``direct-force``) take the fields
of their class.  The observer-based laws of chapter 6 take design keys, from
which the state feedback and the observer are designed, and the fields of
their law::

    type = "observer-impedance" | "observer-compliance" | "observer-direct-force"
    K, D           LQR weights on motor position and velocity, Qc = diag(K, D, q3, q4)
    R = 1000       weight on the torque            (eqs. (6.1)-(6.2))
    q3, q4 = 0.01  weights on arm position and velocity
    observer       "butterworth:110" (radius in rad/s), or a table
                   {type = "butterworth", radius = 110, order = 4} /
                   {type = "kalman", process_noise = .., measurement_noise = ..};
                   either table may add lever_arm (m; Nm of arm torque per N) to
                   feed the measured force into the observer (0, the thesis'
                   observer, by default; load_gain is its deprecated name);
                   default the thesis' Butterworth pattern of radius 110 rad/s
    Ts = 0.005     sample period of the observer and the law (s)
    ...            the law's fields: torque_limit, switch_time, force_scaling,
                   bumpless_time_constant (impedance); force_gain,
                   force_integral_time, reference_gain, position_limits,
                   tracking_time (direct force)

References
----------
Henriksson 2000, eqs. (6.1)-(6.3), (6.8)-(6.10) and Appendix B.4 (``polybutt(4, 110)``).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, fields as dataclass_fields
from typing import Any

from .._core.errors import ParameterError, ScenarioError
from ..control import (ComplianceController, Controller, DirectForceController, ImpedanceController,
                      ObserverComplianceController, ObserverDirectForceController,
                      ObserverImpedanceController, butterworth_observer, kalman_observer,
                      lqr_design)
from ._scenario_fields import (_build, _fail, _integer, _keyed, _missing, _number, _only_keys,
                               _renamed_key)

__all__ = ["CONTROLLER_TYPES", "OBSERVER_CONTROLLER_TYPES", "ALL_CONTROLLER_TYPES",
           "DESIGN_KEYS", "ParsedController", "parse_controller", "is_observer_type"]

CONTROLLER_TYPES: dict[str, type[Controller]] = {
    "impedance": ImpedanceController,
    "compliance": ComplianceController,
    "direct-force": DirectForceController,
}
OBSERVER_CONTROLLER_TYPES: dict[str, type[Controller]] = {
    "observer-impedance": ObserverImpedanceController,
    "observer-compliance": ObserverComplianceController,
    "observer-direct-force": ObserverDirectForceController,
}
ALL_CONTROLLER_TYPES: dict[str, type[Controller]] = {**CONTROLLER_TYPES, **OBSERVER_CONTROLLER_TYPES}
DESIGN_KEYS = ("K", "D", "R", "q3", "q4", "observer", "Ts")
_DEFAULT_OBSERVER = {"type": "butterworth", "radius": 110.0}
_OBSERVER_KEYS = {"butterworth": {"type", "radius", "order", "lever_arm", "load_gain"},
                  "kalman": {"type", "process_noise", "measurement_noise", "lever_arm", "load_gain"}}


def is_observer_type(kind: str) -> bool:
    return kind in OBSERVER_CONTROLLER_TYPES


@dataclass(frozen=True)
class ParsedController:
    """A controller read from a file, with the design keys it was made from.

    ``design`` is None for the chapter-5 laws, else the resolved design keys
    (K, D, R, q3, q4, observer as a table, Ts).
    """

    kind: str
    controller: Controller
    design: dict[str, Any] | None = None


def parse_controller(origin: str, base_type: str | None, base: dict, table: Any, path: str,
                     model) -> ParsedController:
    """The controller of a run: its own table merged over the scenario's ``[controller]``.

    A run table naming no ``type`` or the base's type is merged over the base
    (run values win); another type replaces the base.
    """
    if not isinstance(table, dict):
        raise _fail(origin, path, table, "a table of controller fields")
    own_type = table.get("type")
    if own_type is None or own_type == base_type:
        kind, merged = base_type, {**base, **_keyed(table, path, skip=("type",))}
    else:
        kind, merged = own_type, _keyed(table, path, skip=("type",))
    if kind is None:
        raise _missing(origin, f"{path}.type", f"one of {', '.join(ALL_CONTROLLER_TYPES)}")
    if not isinstance(kind, str) or kind not in ALL_CONTROLLER_TYPES:
        where = f"{path}.type" if own_type is not None else "controller.type"
        raise _fail(origin, where, kind, f"one of {', '.join(ALL_CONTROLLER_TYPES)}")
    if kind in CONTROLLER_TYPES:
        return ParsedController(kind, _build(origin, CONTROLLER_TYPES[kind], merged, path))
    return _observer_law(origin, kind, merged, path, model)


def _observer_law(origin: str, kind: str, merged: dict[str, tuple[Any, str]], path: str,
                  model) -> ParsedController:
    cls = OBSERVER_CONTROLLER_TYPES[kind]
    law_keys = [f.name for f in dataclass_fields(cls) if f.init and f.name not in ("feedback", "observer")]
    allowed = (*DESIGN_KEYS, *law_keys)
    for name, (value, where) in merged.items():
        if name not in allowed:
            raise ScenarioError(f"{origin}: unknown key {where} = {value!r}: expected one of "
                                f"{', '.join(allowed)} ({kind} keys)")
    values = {name: value for name, (value, _) in merged.items()}

    def at(name: str) -> str:
        return merged[name][1] if name in merged else f"{path}.{name}"

    design: dict[str, Any] = {
        "K": _number(origin, values, "K", at("K"), minimum=0.0),
        "D": _number(origin, values, "D", at("D"), minimum=0.0),
        "R": _number(origin, values, "R", at("R"), default=1000.0, positive=True),
        "q3": _number(origin, values, "q3", at("q3"), default=0.01, minimum=0.0),
        "q4": _number(origin, values, "q4", at("q4"), default=0.01, minimum=0.0),
        "Ts": _number(origin, values, "Ts", at("Ts"), default=0.005, positive=True),
    }
    try:
        feedback = lqr_design(model, K=design["K"], D=design["D"], R=design["R"],
                              q3=design["q3"], q4=design["q4"])
    except ParameterError as exc:
        raise ScenarioError(f"{origin}: {path} (K, D, R, q3, q4): {exc}") from None
    observer, design["observer"] = _observer(origin, values.get("observer", _DEFAULT_OBSERVER),
                                             at("observer"), model, design["Ts"])
    law_fields = {name: merged[name] for name in law_keys if name in merged}
    controller = _build(origin, cls, law_fields, path, fixed={"feedback": feedback, "observer": observer})
    return ParsedController(kind, controller, design)


def _observer(origin: str, value: Any, where: str, model, Ts: float):
    """(ObserverDesign, its keys as a table) from ``"butterworth:110"`` or a table."""
    if isinstance(value, str):
        name, _, radius = value.partition(":")
        if name.strip() != "butterworth":
            raise _fail(origin, where, value,
                        "'butterworth:<radius in rad/s>' or a table {type = 'butterworth' | 'kalman', ...}")
        table: dict[str, Any] = {"type": "butterworth"}
        if radius.strip():
            try:
                table["radius"] = float(radius)
            except ValueError:
                raise _fail(origin, where, value, "'butterworth:<radius in rad/s>', e.g. 'butterworth:110'") from None
    elif isinstance(value, Mapping):
        table = dict(value)
    else:
        raise _fail(origin, where, value, "'butterworth:<radius>' or a table {type = ...}")
    kind = table.get("type")
    if kind not in _OBSERVER_KEYS:
        if kind is None:
            raise _missing(origin, f"{where}.type", f"one of {', '.join(_OBSERVER_KEYS)}")
        raise _fail(origin, f"{where}.type", kind, f"one of {', '.join(_OBSERVER_KEYS)}")
    _only_keys(origin, table, where, _OBSERVER_KEYS[kind])
    table = _renamed_key(origin, table, "load_gain", "lever_arm", where)
    order = len(model.A)
    try:
        # the lever arm through which the measured force enters the observer (0: the thesis')
        g_o = _number(origin, table, "lever_arm", f"{where}.lever_arm", default=0.0, minimum=0.0)
        if kind == "butterworth":
            radius = _number(origin, table, "radius", f"{where}.radius", default=110.0, positive=True)
            order_ = _integer(origin, table, "order", f"{where}.order", default=order, minimum=1)
            if order_ != order:
                raise _fail(origin, f"{where}.order", order_, f"the model order {order}")
            return (butterworth_observer(model, radius=radius, order=order_, Ts=Ts, lever_arm=g_o),
                    {"type": kind, "radius": radius, "order": order_, "lever_arm": g_o})
        q = _number(origin, table, "process_noise", f"{where}.process_noise", positive=True)
        r = _number(origin, table, "measurement_noise", f"{where}.measurement_noise", positive=True)
        return (kalman_observer(model, q, r, Ts=Ts, lever_arm=g_o),
                {"type": kind, "process_noise": q, "measurement_noise": r, "lever_arm": g_o})
    except ParameterError as exc:
        raise ScenarioError(f"{origin}: {where}: {exc}") from None
