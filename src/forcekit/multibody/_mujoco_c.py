"""MuJoCo's C functions for compiled code: the shared library loaded into the JIT, by name.

The Python bindings' calls cost ~0.5 us each in argument conversion; compiled code
calls the same C functions of the same library (``libmujoco`` next to the
bindings) directly, on the addresses of the bindings' ``MjModel``/``MjData``
(``_address``).  This module loads the library into the JIT; each kernel module
declares the functions it calls by symbol name (``numba.types.ExternalFunction``,
in the kernel's own file, so that Numba's cache, which tracks only that file, is
invalidated with the declarations) and stays cacheable.  :data:`AVAILABLE` is
False where the library is not found (the callers then use the bindings).

References
----------
MuJoCo's API reference (``mujoco.h``): ``mj_kinematics``, ``mj_comPos``,
``mj_crb``, ``mj_fullM``, ``mj_jacSite``, ``mj_comVel``, ``mj_rne``, ``mj_step``,
``mj_step2``, ``mj_forward``.
"""

from __future__ import annotations

import glob
import os

__all__ = ["AVAILABLE"]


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
