"""Small validators shared by the frozen value classes.

Each returns the cleaned value or raises :class:`~forcekit.ParameterError` with a
message of the form ``"<owner>.<field> = <value>: expected <what>"``.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from .errors import ParameterError


def _fail(name: str, value: Any, expected: str) -> ParameterError:
    return ParameterError(f"{name} = {value!r}: expected {expected}")


def real(name: str, value: Any, *, allow_inf: bool = False) -> float:
    """A finite real number (or +-inf where ``allow_inf``)."""
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise _fail(name, value, "a real number")
    value = float(value)
    if math.isnan(value) or (math.isinf(value) and not allow_inf):
        raise _fail(name, value, "a finite real number")
    return value


def positive(name: str, value: Any, *, allow_inf: bool = False) -> float:
    """A real number > 0."""
    value = real(name, value, allow_inf=allow_inf)
    if value <= 0:
        raise _fail(name, value, "a number > 0")
    return value


def nonnegative(name: str, value: Any, *, allow_inf: bool = False) -> float:
    """A real number >= 0."""
    value = real(name, value, allow_inf=allow_inf)
    if value < 0:
        raise _fail(name, value, "a number >= 0")
    return value


def matrix(name: str, value: Any, shape: tuple[int | None, int | None]) -> np.ndarray:
    """A finite 2-D float array of the given shape (``None`` = any size)."""
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise _fail(name, value, f"a numeric array of shape {shape}") from None
    if arr.ndim == 1 and shape[0] == 1:
        arr = arr.reshape(1, -1)
    if arr.ndim != 2 or any(s is not None and s != a for s, a in zip(shape, arr.shape)):
        raise _fail(name, f"<array of shape {arr.shape}>", f"shape {shape}")
    if not np.all(np.isfinite(arr)):
        raise _fail(name, arr.tolist(), "finite entries")
    arr.setflags(write=False)
    return arr


def frozen(value: Any, dtype=None) -> np.ndarray:
    """A read-only copy of ``value`` as an array (for fields of frozen value classes)."""
    arr = np.array(value, dtype=dtype)
    arr.setflags(write=False)
    return arr
