"""Numba's on-disk cache, kept honest across edits of the kernel sources.

Numba invalidates a cached function only when its own file changes, not when
a compiled function it calls (in another module) does.  The simulator's loop
inlines the controller kernels of :mod:`forcekit.control._kernels`, so an edit
there could otherwise run stale machine code.  Before any kernel is compiled,
this module compares a digest of all kernel sources with the one recorded at
the last compilation and drops the cache files of every kernel module when
they differ.

:func:`twin` compiles a plain numeric function (scalars and arrays in, no Python
objects) unchanged, so one source serves the Python engine (which calls it
directly) and the compiled engine (which calls its twin).  The plain functions
it calls by name are compiled the same way and bound in the twin's globals.
"""

from __future__ import annotations

import contextlib
import hashlib
import types
from pathlib import Path

_ROOT = Path(__file__).resolve().parent.parent   # the forcekit package
KERNEL_SOURCES = (
    _ROOT / "control" / "_kernels.py",
    _ROOT / "control" / "_layout.py",
    _ROOT / "control" / "_measurement.py",
    _ROOT / "control" / "_signals.py",
    _ROOT / "_core" / "expm.py",
    _ROOT / "simulation" / "_kernel.py",
    _ROOT / "simulation" / "_hybrid.py",
    _ROOT / "models" / "_contact.py",
    _ROOT / "models" / "_friction.py",
    _ROOT / "models" / "_sensors.py",
)


def _digest() -> str:
    h = hashlib.sha256()
    for path in KERNEL_SOURCES:
        with contextlib.suppress(OSError):
            h.update(path.read_bytes())
    return h.hexdigest()


def purge_stale_cache() -> None:
    """Remove numba cache files of the kernel modules if any kernel source changed."""
    stamp = _ROOT / "__pycache__" / "numba-kernels.sha256"
    digest = _digest()
    with contextlib.suppress(OSError):
        if stamp.read_text() == digest:
            return
    with contextlib.suppress(OSError):
        for src in KERNEL_SOURCES:
            for f in (src.parent / "__pycache__").glob(f"{src.stem}.*.nb[ic]"):
                f.unlink(missing_ok=True)
        stamp.parent.mkdir(exist_ok=True)
        stamp.write_text(digest)


purge_stale_cache()


_TWINS: dict = {}


def inline(fn):
    """Mark a plain function to be inlined where its compiled twin is called (a small one in a hot loop).

    The function itself is returned unchanged: Python callers see no difference.
    """
    fn.__forcekit_inline__ = True
    return fn


def twin(fn):
    """The compiled twin of the plain function ``fn`` (``numba.njit``, cached, no GIL), made once.

    Globals of ``fn`` that are plain forcekit functions are replaced by their own
    twins (recursively); compiled functions, modules and constants are kept.  A
    function marked with :func:`inline` is inlined into its compiled callers.
    """
    found = _TWINS.get(fn)
    if found is not None:
        return found
    from numba import njit
    from numba.core.registry import CPUDispatcher

    env = dict(fn.__globals__)
    for name in fn.__code__.co_names:
        g = env.get(name)
        if (isinstance(g, types.FunctionType) and not isinstance(g, CPUDispatcher)
                and (g.__module__ or "").startswith("forcekit.")):
            env[name] = twin(g)
    copy = types.FunctionType(fn.__code__, env, fn.__name__, fn.__defaults__, fn.__closure__)
    copy.__qualname__, copy.__module__, copy.__doc__ = fn.__qualname__, fn.__module__, fn.__doc__
    options = {"inline": "always"} if getattr(fn, "__forcekit_inline__", False) else {}
    compiled = njit(cache=True, nogil=True, **options)(copy)
    _TWINS[fn] = compiled
    return compiled
