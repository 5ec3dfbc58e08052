"""Sampled-data hybrid simulation of force-controlled joints.

The names below load on first use (PEP 562), so that importing the registry
(``list_scenarios``, ``load_scenario``, ...) does not compile the kernels.
"""

from __future__ import annotations

from .._lazy import lazy_attributes
from ._registry import (list_scenarios, load_scenario, register_scenario, require_command,
                        scenario_commands, scenario_directory, validate_name)

# name -> the submodule that defines it
_LAZY = {
    "STATUS_NAMES": "._batch", "BatchResult": "._batch", "simulate_batch": "._batch",
    "replay": "._replay",
    "SimulationResult": "._result",
    "simulate": "._simulator",
    "METRICS": "._scenario", "CheckResult": "._scenario", "CheckSpec": "._scenario",
    "Metric": "._scenario", "RunOutcome": "._scenario", "RunSpec": "._scenario",
    "Scenario": "._scenario", "ScenarioOutcome": "._scenario",
    "STATUSES": "._scenario", "within_tolerance": "._scenario",
}

__all__ = ["simulate", "replay", "SimulationResult", "simulate_batch", "BatchResult", "STATUS_NAMES"]
__all__ += [
    "Scenario",
    "RunSpec",
    "CheckSpec",
    "ScenarioOutcome",
    "RunOutcome",
    "CheckResult",
    "Metric",
    "METRICS",
    "load_scenario",
    "list_scenarios",
    "register_scenario",
    "scenario_directory",
    "STATUSES",
    "scenario_commands",
    "require_command",
    "validate_name",
    "within_tolerance",
]


__getattr__, __dir__ = lazy_attributes(__name__, _LAZY, globals())
