"""Numba's on-disk cache, kept honest across edits of the kernel sources.

Numba invalidates a cached function only when its own file changes, not when
a compiled function it calls (in another module) does.  The simulator's loop
inlines the controller kernels of :mod:`forcekit.control._kernels`, so an edit
there could otherwise run stale machine code.  Before any kernel is compiled,
this module compares a digest of all kernel sources with the one recorded at
the last compilation and drops the cache files of every kernel module when
they differ.
"""

from __future__ import annotations

import contextlib
import hashlib
from pathlib import Path

_ROOT = Path(__file__).resolve().parent.parent   # the forcekit package
KERNEL_SOURCES = (
    _ROOT / "control" / "_kernels.py",
    _ROOT / "control" / "_layout.py",
    _ROOT / "control" / "_measurement.py",
    _ROOT / "control" / "_signals.py",
    _ROOT / "_core" / "expm.py",
    _ROOT / "simulation" / "_kernel.py",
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
