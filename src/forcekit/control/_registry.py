"""The one registry of controller laws and their compiled kernels.

A law class registers its kernel once, where it is defined::

    @register_kernel("impedance_step")          # a built-in kernel, by name
    class ImpedanceController(Controller): ...

    @register_kernel(my_step)                   # a user's kernel: step(p, s, m) -> u
    class MyLaw(Controller): ...

A built-in kernel is named by its function in :mod:`forcekit.control.kernels`
(resolved there, so registering a law does not load Numba); its ``kind`` is the
kernel's position in that module's dispatch table, which only the registry reads.
A user's kernel is a plain Python function ``step(p, s, m) -> u`` (``p`` the
packed parameters, read only; ``s`` the state, updated in place; ``m`` the
measurement vector): the law's :meth:`~forcekit.control.Controller.step` calls it
as written, and the compiled engine compiles it once with Numba (a ``cfunc``
passed to the compiled loop as a function pointer, so the loop itself stays
compiled and cached once for every law).  Consumers ask the law (``has_kernel``)
or this registry, never a kind number.

References
----------
Numba's first-class function types (``cfunc`` objects as arguments) for the
user kernels.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from .._core.errors import ParameterError

__all__ = ["KernelEntry", "register_kernel", "registered_laws", "kernel_entry", "USER_KIND"]

#: The kind the compiled loop reads as "call the user kernel passed beside it".
USER_KIND = -1


@dataclass(frozen=True)
class KernelEntry:
    """One registered law class and its kernel.

    Attributes
    ----------
    law : type
        The law class (a :class:`~forcekit.control.Controller` subclass).
    kernel : str or callable
        The built-in kernel's name in :mod:`forcekit.control.kernels`, or the
        user's ``step(p, s, m) -> u``.
    """

    law: type
    kernel: str | Callable[..., float]

    @property
    def builtin(self) -> bool:
        """True for a kernel shipped in :mod:`forcekit.control.kernels`."""
        return isinstance(self.kernel, str)

    @property
    def kind(self) -> int:
        """The compiled loop's dispatch code: the built-in kernel's slot, or :data:`USER_KIND`."""
        if not self.builtin:
            return USER_KIND
        from ._layout import BUILTIN_KERNELS

        return BUILTIN_KERNELS.index(self.kernel)


_ENTRIES: dict[type, KernelEntry] = {}


def register_kernel(kernel: str | Callable[..., float]) -> Callable[[type], type]:
    """Class decorator: register a law class with its compiled kernel.

    Parameters
    ----------
    kernel : str or callable
        A built-in kernel's name (``"impedance_step"``), or a user's
        ``step(p, s, m) -> u`` written in the subset of Python that Numba
        compiles (plain arithmetic on floats and the three arrays).

    Returns
    -------
    callable
        The decorator; it returns the class unchanged.

    Raises
    ------
    ParameterError
        An unknown built-in name, a kernel that is neither a name nor callable,
        or a class registered twice with different kernels.
    """
    if isinstance(kernel, str):
        from ._layout import BUILTIN_KERNELS

        if kernel not in BUILTIN_KERNELS:
            raise ParameterError(f"kernel = {kernel!r}: expected one of {', '.join(BUILTIN_KERNELS)} "
                                 "or a step(p, s, m) function")
    elif not callable(kernel):
        raise ParameterError(f"kernel = {kernel!r}: expected a built-in kernel name or a step(p, s, m) function")

    def decorate(cls: type) -> type:
        if not isinstance(cls, type):
            raise ParameterError(f"register_kernel: {cls!r} is not a class")
        old = _ENTRIES.get(cls)
        if old is not None and old.kernel is not kernel and old.kernel != kernel:
            raise ParameterError(f"{cls.__name__} is registered already (with {old.kernel!r})")
        _ENTRIES[cls] = KernelEntry(cls, kernel)
        return cls

    return decorate


def kernel_entry(law: Any) -> KernelEntry | None:
    """The registry entry of a law (instance or class), or None if it has no kernel."""
    cls = law if isinstance(law, type) else type(law)
    return _ENTRIES.get(cls)


def registered_laws(*, builtin: bool | None = None) -> tuple[type, ...]:
    """The registered law classes, in registration order (``builtin`` filters)."""
    return tuple(e.law for e in _ENTRIES.values() if builtin is None or e.builtin == builtin)
