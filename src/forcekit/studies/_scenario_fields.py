"""Reading scenario tables: every helper names the key path of a bad value.

Errors are :class:`~forcekit.ScenarioError` with messages of the form
``"<file>: <key path> = <value>: expected <what>"``, so a user can find the
offending line.  The signal tables (``{type = "steps", ...}``) are read here too.
"""

from __future__ import annotations

import dataclasses
import math
import re
import warnings
from collections.abc import Mapping
from typing import Any

from .._core.errors import ParameterError, ScenarioError
from ..signals import Constant, Signal, Sinusoid, Steps, Table

__all__ = ["SIGNAL_TYPES"]

# signal type -> (class, {file key: class field})
SIGNAL_TYPES: dict[str, tuple[type, dict[str, str]]] = {
    "constant": (Constant, {"value": "level"}),
    "sinusoid": (Sinusoid, {k: k for k in ("mean", "amplitude", "period", "phase", "start")}),
    "steps": (Steps, {k: k for k in ("initial", "times", "values")}),
    "table": (Table, {k: k for k in ("times", "values")}),
}


def _fail(origin: str, path: str, value: Any, expected: str) -> ScenarioError:
    return ScenarioError(f"{origin}: {path} = {value!r}: expected {expected}")


def _missing(origin: str, path: str, expected: str) -> ScenarioError:
    return ScenarioError(f"{origin}: {path} is missing: expected {expected}")


def _only_keys(origin: str, table: Mapping, path: str, allowed) -> None:
    for key, value in table.items():
        if key not in allowed:
            where = f"{path}.{key}" if path else key
            raise ScenarioError(f"{origin}: unknown key {where} = {value!r}: "
                                f"expected one of {', '.join(sorted(allowed))}")


def _table(origin: str, table: Mapping, key: str, path: str, required: bool = False) -> dict | None:
    value = table.get(key)
    if value is None:
        if required:
            raise _missing(origin, path, "a table")
        return None
    if not isinstance(value, dict):
        raise _fail(origin, path, value, "a table")
    return value


def _text(origin: str, table: Mapping, key: str, path: str, default: str | None = None) -> str:
    value = table.get(key, default)
    if value is None:
        raise _missing(origin, path, "a string")
    if not isinstance(value, str) or not value.strip():
        raise _fail(origin, path, value, "a non-empty string")
    return value


def _number(origin: str, table: Mapping, key: str, path: str, *, default: float | None = None,
            minimum: float | None = None, positive: bool = False) -> float:
    value = table.get(key, default)
    if value is None:
        raise _missing(origin, path, "a number")
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise _fail(origin, path, value, "a number")
    if not math.isfinite(value):
        raise _fail(origin, path, value, "a finite number")
    if positive and value <= 0:
        raise _fail(origin, path, value, "a number > 0")
    if minimum is not None and value < minimum:
        raise _fail(origin, path, value, f"a number >= {minimum:g}")
    return float(value)


def _tupled(value: Any) -> Any:
    return tuple(_tupled(v) for v in value) if isinstance(value, list) else value


def _keyed(table: Mapping, path: str, skip: tuple[str, ...] = ()) -> dict[str, tuple[Any, str]]:
    """{field: (value, key path)} of a table, so errors can point into the file."""
    return {k: (v, f"{path}.{k}") for k, v in table.items() if k not in skip}


def _build(origin: str, cls: type, fields: dict[str, tuple[Any, str]], path: str,
           fixed: Mapping[str, Any] | None = None) -> Any:
    """``cls(**fixed, **values)``; the class's ParameterError is re-worded with the key path.

    ``fixed`` holds fields the file does not set (designs built from other keys).
    """
    fixed = dict(fixed or {})
    known = {f.name: f for f in dataclasses.fields(cls) if f.init and f.name not in fixed}
    for name, (value, where) in fields.items():
        if name not in known:
            raise ScenarioError(f"{origin}: unknown key {where} = {value!r}: expected one of "
                                f"{', '.join(known)} ({cls.__name__} fields)")
        if isinstance(value, dict):
            raise _fail(origin, where, value, "a value, not a table")
        if known[name].type == "int" and (isinstance(value, bool) or not isinstance(value, int)):
            raise _fail(origin, where, value, "a whole number")
    needed = [n for n, f in known.items() if n not in fields
              and f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING]
    if needed:
        raise _missing(origin, f"{path}.{needed[0]}", f"a value ({cls.__name__} needs {', '.join(needed)})")
    try:
        return cls(**fixed, **{n: _tupled(v) for n, (v, _) in fields.items()})
    except ParameterError as exc:
        raise ScenarioError(_reworded(origin, str(exc), cls.__name__, fields, path)) from None
    except (TypeError, ValueError) as exc:
        raise ScenarioError(f"{origin}: {path}: {exc}") from None


def _reworded(origin: str, message: str, owner: str, fields: dict, path: str) -> str:
    match = re.match(rf"{re.escape(owner)}\.(\w+)(.*)", message, re.S)
    if match and match.group(1) in fields:
        return f"{origin}: {fields[match.group(1)][1]}{match.group(2)}"
    if match:
        return f"{origin}: {path}.{match.group(1)}{match.group(2)}"
    if message.startswith(owner):
        return f"{origin}: {path}{message[len(owner):]}"
    return f"{origin}: {path}: {message}"


def _signal(origin: str, value: Any, path: str, *, allow_inf: bool = False) -> Signal:
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        if math.isnan(value) or (math.isinf(value) and not allow_inf):
            raise _fail(origin, path, value, "a finite number or a signal table")
        return Constant(float(value))
    if not isinstance(value, dict):
        raise _fail(origin, path, value, "a number or a table {type = ...}")
    kind = value.get("type")
    if not isinstance(kind, str) or kind not in SIGNAL_TYPES:
        if kind is None:
            raise _missing(origin, f"{path}.type", f"one of {', '.join(SIGNAL_TYPES)}")
        raise _fail(origin, f"{path}.type", kind, f"one of {', '.join(SIGNAL_TYPES)}")
    cls, names = SIGNAL_TYPES[kind]
    _only_keys(origin, value, path, {"type", *names})
    return _build(origin, cls, {names[k]: (v, f"{path}.{k}") for k, v in value.items() if k != "type"},
                  path)


def _run_signal(origin: str, value: Any, path: str, wrapper_key: str, allow_inf: bool) -> Signal:
    if isinstance(value, dict) and "type" not in value:  # {value = ..} / {position = ..}
        _only_keys(origin, value, path, {wrapper_key})
        if wrapper_key not in value:
            raise _missing(origin, f"{path}.{wrapper_key}", "a number or a signal table")
        return _signal(origin, value[wrapper_key], f"{path}.{wrapper_key}", allow_inf=allow_inf)
    return _signal(origin, value, path, allow_inf=allow_inf)


def _integer(origin: str, table: Mapping, key: str, path: str, *, default: int | None = None,
             minimum: int | None = None) -> int:
    value = table.get(key, default)
    if value is None:
        raise _missing(origin, path, "a whole number")
    if isinstance(value, bool) or not isinstance(value, int):
        raise _fail(origin, path, value, "a whole number")
    if minimum is not None and value < minimum:
        raise _fail(origin, path, value, f"a whole number >= {minimum}")
    return value


def _is_zero(signal: Signal) -> bool:
    """True for the constant zero signal (no external force)."""
    return isinstance(signal, Constant) and signal.level == 0.0


def _renamed_key(origin: str, table: Mapping, old: str, new: str, path: str) -> dict:
    """``table`` with its deprecated key ``old`` read as ``new`` (a DeprecationWarning).

    Works on plain tables and on :func:`_keyed` ones; giving both keys is an error.
    """
    if old not in table:
        return dict(table)
    if new in table:
        raise ScenarioError(f"{origin}: {path}: both {new} and {old} are given: expected only {new} "
                            f"({old} is its deprecated name)")
    warnings.warn(f"{origin}: {path}.{old} is deprecated: write {path}.{new} (the same value)",
                  DeprecationWarning, stacklevel=3)
    return {(new if k == old else k): v for k, v in table.items()}
