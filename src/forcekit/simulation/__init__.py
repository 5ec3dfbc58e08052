"""Sampled-data hybrid simulation of force-controlled joints.

A :class:`World` (the plant, contact, surface, friction, sensors, external
force, physics step and initial state) and a controller make a run:
:func:`simulate`, :func:`simulate_batch`, or the runtime's simulated joint, which
steps the same :func:`prepare`-d run with :class:`PlantStepper`.  :func:`plan` prepares
a compiled run once (:class:`Plan`, ``.run()``); :func:`simulate` keeps the plans of
its recent calls, so a repeated call pays little more than the compiled loop.

The names below load on first use (PEP 562), so that importing the package
does not compile the kernels.  Scenarios and studies are in :mod:`forcekit.studies`.
"""

from __future__ import annotations

from .._core.lazy import lazy_attributes

# name -> the submodule that defines it
_LAZY = {
    "STATUS_NAMES": "._batch", "BatchResult": "._batch", "simulate_batch": "._batch",
    "replay": "._replay",
    "SimulationResult": "._result",
    "simulate": "._simulator",
    "World": "._world", "as_world": "._world",
    "prepare": "._simulator", "PlantStepper": "._stepper",
    "sample_count": "._plan", "substeps": "._plan",
    "plan": "._setup", "Plan": "._setup", "clear_plan_cache": "._setup",
}

__all__ = ["simulate", "replay", "SimulationResult", "simulate_batch", "BatchResult", "STATUS_NAMES",
           "World", "as_world", "prepare", "PlantStepper", "sample_count", "substeps",
           "plan", "Plan", "clear_plan_cache"]


__getattr__, __dir__ = lazy_attributes(__name__, _LAZY, globals())
