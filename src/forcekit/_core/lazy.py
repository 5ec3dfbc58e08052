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

__all__ = ["lazy_attributes", "lazy_module"]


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


class _LazyModule:
    """Stands for a module and imports it on the first attribute read."""

    def __init__(self, name: str) -> None:
        self._name = name

    def __getattr__(self, attr: str) -> Any:
        module = importlib.import_module(self._name)
        self.__dict__.update(vars(module))   # later reads find the attribute directly
        return getattr(module, attr)

    def __repr__(self) -> str:
        return f"<module {self._name!r}, imported on first use>"


def lazy_module(name: str) -> Any:
    """A stand-in for ``import name`` that imports the module on first use.

    For a library a module needs in some of its functions only, such as
    ``scipy.linalg`` (~0.25 s to import) in a module that reading a scenario file
    loads for its data types.
    """
    return _LazyModule(name)
