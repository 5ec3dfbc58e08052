"""Deprecated alias of :mod:`forcekit.control`, the package's name before 0.2."""

from __future__ import annotations

import warnings

from . import control as _control


def __getattr__(name: str):
    if name.startswith("__"):
        raise AttributeError(name)
    warnings.warn("forcekit.design is now forcekit.control; import from there",
                  DeprecationWarning, stacklevel=2)
    return getattr(_control, name)
