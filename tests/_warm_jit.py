"""Compile the simulator's loops once, before the test workers start (run by tests/conftest.py).

``python tests/_warm_jit.py single LOCKS`` compiles the one-run loop (``run_core``),
``... batch LOCKS`` the blocked batch loop (``run_blocks``) and ``... general LOCKS``
the general batch loop (``run_batch``) and the runtime's compiled plant step; Numba writes them to its on-disk cache,
which every worker and every ``forcekit`` subprocess then loads instead of
compiling the same kernels again.  LOCKS is the directory of the compilation locks
(:func:`lock_compilations`), which the workers take too.

Imported as a module (by the conftest, for :func:`lock_compilations`) it imports
nothing heavy.
"""

from __future__ import annotations

import sys
from pathlib import Path


def lock_compilations(lock_dir: str) -> None:
    """Compile each cached Numba kernel in one process at a time; another then loads it.

    Numba writes a compiled kernel to its on-disk cache only when its compilation ends, so
    two workers that need the same kernel at the same time (the arm's task kernels, say:
    a minute of CPU) would both compile it.  Here a process compiling a cached function
    holds a file lock named after the function and its signature; a process that wants
    the same one (itself, or as a callee of its own kernel) waits, then finds it in the
    cache.  The locks are taken inside Numba's own compiler lock (one compiling thread per
    process) and in the order of the calls (a kernel before its callees; no kernel calls
    itself), so none can deadlock; a lock dies with its process.
    """
    import fcntl
    import hashlib

    try:
        from numba.core import sigutils
        from numba.core.caching import NullCache
        from numba.core.compiler_lock import global_compiler_lock
        from numba.core.dispatcher import Dispatcher
    except ImportError:   # pragma: no cover - a Numba without these: compile as it does
        return
    compile_unlocked = Dispatcher.compile

    def compile_locked(self, sig):
        if isinstance(getattr(self, "_cache", None), (NullCache, type(None))):
            return compile_unlocked(self, sig)
        with global_compiler_lock:
            if self.overloads.get(tuple(sigutils.normalize_signature(sig)[0])) is not None:
                return compile_unlocked(self, sig)       # compiled here already
            name = f"{self.py_func.__module__}.{self.py_func.__qualname__}{sig}"
            path = Path(lock_dir) / (hashlib.sha1(name.encode()).hexdigest() + ".lock")
            with open(path, "w") as lock:
                fcntl.flock(lock, fcntl.LOCK_EX)
                return compile_unlocked(self, sig)

    Dispatcher.compile = compile_locked


def main(which: str) -> None:
    from forcekit.control import ImpedanceController
    from forcekit.models import ContactSpring, irb2000_joint1
    from forcekit.simulation import World, simulate, simulate_batch

    world = World(irb2000_joint1(), ContactSpring(k=5.0), surface=0.01)
    law = ImpedanceController(K=5.0, D=1.0)
    if which == "single":
        simulate(world, law, duration=0.01, reference=0.1)
    elif which == "batch":
        simulate_batch(world, law, params={"k": [5.0]}, duration=0.01, reference=0.1)
    else:   # recording takes a sweep off the blocked engine; the runtime's joint steps its plant
        simulate_batch(world, law, params={"k": [5.0]}, duration=0.01, reference=0.1, record=True)
        from forcekit.runtime import SimulatedJoint

        joint = SimulatedJoint(world)
        joint.start(0.005, 10)
        joint.warm_up()


if __name__ == "__main__":
    if len(sys.argv) > 2:
        lock_compilations(sys.argv[2])
    main(sys.argv[1])
