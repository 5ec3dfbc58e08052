"""Package attributes that load on first use (PEP 562).

A package lists which submodule defines each name; importing the package then
costs nothing, and the first ``package.name`` imports that submodule.  This is
what keeps ``forcekit --help`` and ``forcekit scenarios`` free of the compiled
kernels, SciPy and CVXPY.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable, Mapping
from typing import Any

__all__ = ["lazy_attributes"]


def lazy_attributes(package: str, table: Mapping[str, str],
                    namespace: dict[str, Any]) -> tuple[Callable[[str], Any], Callable[[], list[str]]]:
    """``(__getattr__, __dir__)`` for ``package``, loading ``table[name]`` (a relative
    module name such as ``"._batch"``) on first access and caching it in ``namespace``."""

    def __getattr__(name: str) -> Any:
        if name in table:
            value = getattr(importlib.import_module(table[name], package), name)
            namespace[name] = value
            return value
        raise AttributeError(f"module {package!r} has no attribute {name!r}")

    def __dir__() -> list[str]:
        return sorted({*namespace, *table})

    return __getattr__, __dir__
