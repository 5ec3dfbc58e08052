"""Sampled-data hybrid simulation of force-controlled joints."""

from ._batch import STATUS_NAMES, BatchResult, simulate_batch
from ._replay import replay
from ._result import SimulationResult
from ._simulator import simulate
from ._scenario import (
    METRICS,
    STATUSES,
    CheckResult,
    CheckSpec,
    Metric,
    RunOutcome,
    RunSpec,
    Scenario,
    ScenarioOutcome,
    list_scenarios,
    load_scenario,
    register_scenario,
    require_command,
    scenario_commands,
    scenario_directory,
    validate_name,
    within_tolerance,
)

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
