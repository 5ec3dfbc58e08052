"""Compile the simulator's loops once, before the test workers start (run by tests/conftest.py).

``python tests/_warm_jit.py single`` compiles the one-run loop (``run_core``),
``... batch`` the parallel batch loop (``run_batch``); Numba writes both to its
on-disk cache, which every worker and every ``forcekit`` subprocess then loads
instead of compiling the same kernels again.
"""

from __future__ import annotations

import sys

from forcekit.models import ContactSpring, irb2000_joint1
from forcekit.control import ImpedanceController
from forcekit.simulation import World, simulate, simulate_batch

if __name__ == "__main__":
    world = World(irb2000_joint1(), ContactSpring(k=5.0), surface=0.01)
    law = ImpedanceController(K=5.0, D=1.0)
    if sys.argv[1] == "single":
        simulate(world, law, duration=0.01, reference=0.1)
    else:
        simulate_batch(world, law, params={"k": [5.0]}, duration=0.01, reference=0.1)
