"""MuJoCo's C functions for compiled code: the shared library loaded into the JIT, by name.

The Python bindings' calls cost ~0.5 us each in argument conversion; compiled code
calls the same C functions of the same library (``libmujoco`` next to the
bindings) directly, on the addresses of the bindings' ``MjModel``/``MjData``
(``_address``).  The functions are declared by symbol name
(``numba.types.ExternalFunction``), so the compiled callers stay cacheable.
:data:`AVAILABLE` is False where the library is not found (the callers then use
the bindings).

References
----------
MuJoCo's API reference (``mujoco.h``): ``mj_kinematics``, ``mj_comPos``,
``mj_crb``, ``mj_fullM``, ``mj_jacSite``, ``mj_comVel``, ``mj_rne``, ``mj_step``,
``mj_step2``, ``mj_forward``.
"""

from __future__ import annotations

import glob
import os

from numba import types

__all__ = ["AVAILABLE", "mj_kinematics", "mj_comPos", "mj_crb", "mj_fullM", "mj_jacSite",
           "mj_comVel", "mj_rne", "mj_step", "mj_step2", "mj_forward"]


def _load() -> bool:
    import llvmlite.binding as llvm
    import mujoco

    version = getattr(mujoco, "__version__", "")
    folder = os.path.dirname(mujoco.__file__)
    candidates = sorted(glob.glob(os.path.join(folder, f"libmujoco.so.{version}"))
                        + glob.glob(os.path.join(folder, "libmujoco.so*"))
                        + glob.glob(os.path.join(folder, "libmujoco*.dylib")))
    for path in candidates:
        try:
            llvm.load_library_permanently(path)
            return True
        except RuntimeError:
            continue
    return False


AVAILABLE = _load()

_p, _i, _v = types.uintp, types.intc, types.void
mj_kinematics = types.ExternalFunction("mj_kinematics", _v(_p, _p))
mj_comPos = types.ExternalFunction("mj_comPos", _v(_p, _p))
mj_crb = types.ExternalFunction("mj_crb", _v(_p, _p))
mj_fullM = types.ExternalFunction("mj_fullM", _v(_p, _p, _p))          # (m, d, dst): MuJoCo >= 3.3
mj_jacSite = types.ExternalFunction("mj_jacSite", _v(_p, _p, _p, _p, _i))
mj_comVel = types.ExternalFunction("mj_comVel", _v(_p, _p))
mj_rne = types.ExternalFunction("mj_rne", _v(_p, _p, _i, _p))
mj_step = types.ExternalFunction("mj_step", _v(_p, _p))
mj_step2 = types.ExternalFunction("mj_step2", _v(_p, _p))
mj_forward = types.ExternalFunction("mj_forward", _v(_p, _p))
