"""Sampled-data hybrid simulation of force-controlled joints.

The names below load on first use (PEP 562), so that importing the package
does not compile the kernels.  Scenarios and studies are in :mod:`forcekit.studies`.
"""

from __future__ import annotations

from .._core.lazy import lazy_attributes

# name -> the submodule that defines it
_LAZY = {
    "STATUS_NAMES": "._batch", "BatchResult": "._batch", "simulate_batch": "._batch",
    "replay": "._replay", "sample_count": "._plan",
    "SimulationResult": "._result",
    "simulate": "._simulator",
}

__all__ = ["simulate", "replay", "SimulationResult", "simulate_batch", "BatchResult", "STATUS_NAMES",
           "sample_count"]


__getattr__, __dir__ = lazy_attributes(__name__, _LAZY, globals())
