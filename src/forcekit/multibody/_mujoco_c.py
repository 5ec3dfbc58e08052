"""MuJoCo's C functions for compiled code: the shared library loaded into the JIT, by name.

The Python bindings' calls cost ~0.5 us each in argument conversion; compiled code
calls the same C functions of the same library (``libmujoco`` next to the
bindings) directly, on the addresses of the bindings' ``MjModel``/``MjData``
(``_address``).  This module loads the library into the JIT; each kernel module
declares the functions it calls by symbol name (``numba.types.ExternalFunction``,
in the kernel's own file, so that Numba's cache, which tracks only that file, is
invalidated with the declarations) and stays cacheable.  :data:`AVAILABLE` is
False where the library is not found (the callers then use the bindings).

:func:`data_layout` gives the byte offsets of the few ``mjData`` fields compiled
code reads in place (the contact list and its size, the bad-acceleration warning,
the arena's use), each found on a scratch ``MjData`` by writing a value and
reading it back through the bindings' own accessor (the contact list: after one
contact added by ``mj_addContact``, next to the pointers the bindings expose, as
``mjdata.h`` declares them), or None (the callers then use the bindings).

References
----------
MuJoCo's API reference (``mujoco.h``): ``mj_kinematics``, ``mj_comPos``,
``mj_crb``, ``mj_fullM``, ``mj_jacSite``, ``mj_comVel``, ``mj_rne``, ``mj_step``,
``mj_step2``, ``mj_forward``, ``mj_contactForce``, ``mj_addContact``; ``mjdata.h``.
"""

from __future__ import annotations

import glob
import os

__all__ = ["AVAILABLE", "data_layout"]


_LIBRARY: list[str] = []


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
            _LIBRARY.append(path)
            return True
        except RuntimeError:
            continue
    return False


AVAILABLE = _load()


# --- where compiled code finds MjData's fields --------------------------------------------
# slots of data_layout()'s vector (byte offsets into MjData, and the contact records' layout)
(D_NCON, D_CONTACT, D_STRIDE, D_POS, D_FRAME, D_GEOM, D_BADQACC, D_ARENA_USE, D_STACK_USE) = range(9)
_LAYOUT: list = []


def _scan(get, cell, lo: int, hi: int, step: int):
    """The offset in [lo, hi) at which a value written into a scratch MjData is what the
    bindings' accessor ``get`` reads back (each slot restored at once), or None."""
    magic = 0x2A3B4C5D
    for off in range(lo, hi, step):
        c = cell(off)
        old = c.value
        c.value = magic
        try:
            hit = get() == magic
        finally:
            c.value = old
        if hit:
            return off
    return None


def _find_layout():
    import ctypes

    import mujoco as mj
    import numpy as np

    model = mj.MjModel.from_xml_string("<mujoco/>")
    d = mj.MjData(model)
    base = d._address

    def i32(off):
        return ctypes.c_int32.from_address(base + off)

    def i64(off):
        return ctypes.c_int64.from_address(base + off)

    fw = d.solver_fwdinv.ctypes.data - base          # the diagnostics, then the sizes
    ncon = _scan(lambda: d.ncon, i32, fw, fw + 8192, 4)
    badqacc = _scan(lambda: d.warning[mj.mjtWarning.mjWARN_BADQACC].number, i32, fw, fw + 8192, 4)
    top = d.solver_niter.ctypes.data - base
    arena = _scan(lambda: d.maxuse_arena, i64, 0, top, 8)
    stack = _scan(lambda: d.maxuse_stack, i64, 0, top, 8)
    if None in (ncon, badqacc, arena, stack):
        return None
    # one contact added by MuJoCo itself, to see where the bindings find the contact list
    lib = ctypes.CDLL(_LIBRARY[0])
    lib.mj_addContact.restype = ctypes.c_int
    lib.mj_addContact.argtypes = [ctypes.c_void_p] * 3
    record = np.zeros(1024)
    if lib.mj_addContact(model._address, base, record.ctypes.data) != 0 or d.ncon != 1:
        return None
    c = d.contact
    fields = {name: getattr(c, name).ctypes.data for name in ("dist", "pos", "frame", "geom")}
    start = min(fields.values())
    stride = int(c.frame.strides[0]) if c.frame.ndim == 2 else 0
    # the list's pointer: mjdata.h declares ``contact`` right after cacc, cfrc_int, cfrc_ext
    # (whose addresses the bindings give); it must hold the list the bindings show
    # (read word by word from the sizes on, up to the first match: nothing past the struct)
    word = lambda off: ctypes.c_uint64.from_address(base + off).value    # noqa: E731
    first = ncon + (-ncon) % 8
    ext = next((off for off in range(first, first + 4096, 8) if word(off) == d.cfrc_ext.ctypes.data),
               None)
    contact = None
    if (ext is not None and word(ext - 8) == d.cfrc_int.ctypes.data
            and word(ext - 16) == d.cacc.ctypes.data and word(ext + 8) == start):
        contact = ext + 8
    if contact is None or stride <= 0:
        return None
    out = np.zeros(9, dtype=np.int64)
    out[D_NCON], out[D_CONTACT], out[D_STRIDE] = ncon, contact, stride
    out[D_POS], out[D_FRAME], out[D_GEOM] = (fields[k] - start for k in ("pos", "frame", "geom"))
    out[D_BADQACC], out[D_ARENA_USE], out[D_STACK_USE] = badqacc, arena, stack
    return out


def data_layout():
    """Byte offsets of the MjData fields compiled code reads (the slots ``D_*``), found once
    on a scratch MjData through the bindings' own accessors (each offset confirmed by a value
    written there and read back by the bindings), or None where that fails."""
    if not _LAYOUT:
        try:
            found = _find_layout() if AVAILABLE else None
        except Exception:              # noqa: BLE001 - any surprise: the bindings' path
            found = None
        if found is not None:
            found.setflags(write=False)
        _LAYOUT.append(found)
    return _LAYOUT[0]
