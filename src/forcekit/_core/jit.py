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
    _ROOT / "simulation" / "_series.py",
    _ROOT / "simulation" / "_blocks.py",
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


def _alias_free_pipeline():
    """A Numba compiler whose typed IR has no array aliases ``a = b`` left by inlining.

    Numba's IR inliner (``inline="always"``) binds each parameter of an inlined
    function to the caller's argument by an assignment; every array so bound is
    reference-counted (an atomic increment and decrement) each time the inlined
    code runs, and the compiler keeps most of these pairs.  In a loop calling a
    small inlined function with many array arguments that is most of the cost.
    This pass renames such an alias to its source where both names are bound
    once (so they hold one array throughout): the same code, without the counts.
    """
    from numba.core import ir, types
    from numba.core.compiler import CompilerBase, DefaultPassBuilder
    from numba.core.compiler_machinery import FunctionPass, register_pass
    from numba.core.ir_utils import replace_var_names
    from numba.core.typed_passes import NopythonTypeInference

    @register_pass(mutates_CFG=False, analysis_only=False)
    class DropArrayAliases(FunctionPass):
        _name = "forcekit_drop_array_aliases"

        def __init__(self):
            FunctionPass.__init__(self)

        def run_pass(self, state):
            blocks = state.func_ir.blocks
            bound: dict[str, int] = {}
            for block in blocks.values():
                for stmt in block.body:
                    if isinstance(stmt, ir.Assign):
                        bound[stmt.target.name] = bound.get(stmt.target.name, 0) + 1
            args = set(state.func_ir.arg_names)
            rename: dict[str, str] = {}
            for block in blocks.values():
                for stmt in block.body:
                    if (isinstance(stmt, ir.Assign) and isinstance(stmt.value, ir.Var)
                            and isinstance(state.typemap.get(stmt.target.name), types.Array)
                            and bound[stmt.target.name] == 1 and stmt.target.name not in args
                            and (bound.get(stmt.value.name, 0) == 1
                                 or (stmt.value.name in args and stmt.value.name not in bound))
                            and state.typemap.get(stmt.value.name) == state.typemap[stmt.target.name]):
                        rename[stmt.target.name] = stmt.value.name
            if not rename:
                return False
            for name in list(rename):      # chains a = b, b = c: rename to the first source
                src = rename[name]
                while src in rename:
                    src = rename[src]
                rename[name] = src
            replace_var_names(blocks, rename)
            for block in blocks.values():
                block.body = [s for s in block.body
                              if not (isinstance(s, ir.Assign) and isinstance(s.value, ir.Var)
                                      and s.value.name == s.target.name)]
            return True

    class AliasFreeCompiler(CompilerBase):
        def define_pipelines(self):
            pm = DefaultPassBuilder.define_nopython_pipeline(self.state)
            pm.add_pass_after(DropArrayAliases, NopythonTypeInference)
            pm.finalize()
            return [pm]

    return AliasFreeCompiler


def alias_free_pipeline():
    """The compiler class of :func:`_alias_free_pipeline` (for ``njit(pipeline_class=...)``), made once."""
    found = _TWINS.get(alias_free_pipeline)
    if found is None:
        found = _TWINS[alias_free_pipeline] = _alias_free_pipeline()
    return found
