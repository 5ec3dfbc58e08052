"""The case studies: scenario schema and registry, metrics, predictions, maps, thesis studies.

A scenario is a TOML file (``scenarios/``) or a Python-defined study; both are
listed by :func:`list_scenarios` and built by :func:`load_scenario`.  The
studies compute; :mod:`forcekit.report` draws and writes.  An outcome's
``figures`` are :class:`FigureSpec` values (stem, kind, data: what the figure
shows, with its labels), so loading and running a scenario imports neither
the report nor matplotlib; ``forcekit.report.draw_figure(spec)`` draws one.  The
Python-defined studies are registered here, explicitly, by name, title and
source only: a study's module (and what it imports: the solvers,
python-control, the compiled kernels) loads when the study is loaded, so
listing them stays well under a second.  The names below load on first use
(PEP 562).
"""

from __future__ import annotations

import importlib
from typing import Any

from .._core.lazy import lazy_attributes
from ._registry import (list_scenarios, load_scenario, register_scenario, require_command,
                        scenario_catalogue, scenario_commands, scenario_directory, validate_name)

# name -> the submodule that defines it
_LAZY = {
    "METRICS": "._scenario", "CheckResult": "._scenario", "CheckSpec": "._scenario",
    "Metric": "._scenario", "RunOutcome": "._scenario", "RunSpec": "._scenario",
    "Scenario": "._scenario", "ScenarioOutcome": "._scenario",
    "STATUSES": "._scenario", "within_tolerance": "._scenario",
    "MapSpec": "._map_values", "StabilityMap": "._map_values", "plot_map": "._map_values",
    "evaluate_point": "._map_points", "run_map": "._maps",
    "MAP_KINDS": "._map_values", "parse_axis": "._map_values", "is_certified": "._map_points",
    "check_store": "._maps",
    "safe_gain_spec": "._safe_gains", "safe_gain_counts": "._safe_gains",
    "safe_gain_figure": "._safe_gains", "SAFE_GAIN_CONTROLLERS": "._safe_gains",
    "SAFE_GAIN_OUTCOMES": "._safe_gains",
    "FigureSpec": "._figure_specs", "PANELS": "._figure_specs", "DEFAULT_PANELS": "._figure_specs",
    "Chapter4Outcome": "._chapter4", "VelocityEstimates": "._velocity_estimators",
}

__all__ = [
    "Scenario", "RunSpec", "CheckSpec", "ScenarioOutcome", "RunOutcome", "CheckResult",
    "Metric", "METRICS", "STATUSES", "within_tolerance",
    "load_scenario", "list_scenarios", "register_scenario", "scenario_catalogue",
    "scenario_directory", "scenario_commands", "require_command", "validate_name",
    "MapSpec", "StabilityMap", "plot_map", "evaluate_point", "run_map",
    "MAP_KINDS", "parse_axis", "is_certified", "check_store",
    "safe_gain_spec", "safe_gain_counts", "safe_gain_figure", "SAFE_GAIN_CONTROLLERS", "SAFE_GAIN_OUTCOMES",
    "FigureSpec", "PANELS", "DEFAULT_PANELS", "Chapter4Outcome", "VelocityEstimates",
    "STUDIES",
]


class _Study:
    """Registers a study by name, title and source; builds it from its module when loaded."""

    def __init__(self, module: str, factory: str, title: str, source: str,
                 commands: tuple[str, ...] = ("reproduce",)) -> None:
        self.module, self.factory, self.title, self.source = module, factory, title, source
        self.commands = commands

    def __call__(self) -> Any:
        return getattr(importlib.import_module(self.module, __name__), self.factory)()

    def __repr__(self) -> str:
        return f"<study {self.module[1:]}.{self.factory}>"


#: name -> (module, factory, title, source); tests/test_cli_startup.py checks them against the studies
STUDIES: dict[str, tuple[str, str, str, str]] = {
    "velocity-estimation": (
        "._velocity_study", "VelocityEstimationStudy",
        "Velocity estimates: observers vs differentiated, low-pass filtered position",
        "Henriksson 2000, sec. 6.3 (Fig 6.3 vs Fig 5.5); resolver ripple eqs. (7.1)-(7.2), sec. 7.1"),
    "ch4": (
        "._chapter4", "Chapter4Study",
        "Identification of joint one: step, PRBS, ARMAX and grey-box fit (chapter 4)",
        "Henriksson 2000, sec. 4.2-4.5, eqs. (4.4)-(4.7), Figs 4.2-4.7, Appendix B"),
    "stability-5.4": (
        "._stability", "PiecewiseQuadraticStudy",
        "Piecewise-quadratic Lyapunov certificate of PI impedance control (5.9)",
        "Henriksson 2000, sec. 5.4 (eq. (5.9), worked example), Appendix A, B.3"),
    "popov-fig6.2": (
        "._stability", "PopovStudy",
        "Popov criterion for the contact loop of observer-based impedance control (6.8)",
        "Henriksson 2000, sec. 6.3, Figs 6.1-6.2"),
    "measured-data": (
        "._measured_data", "MeasuredDataStudy",
        "Measured data: EMPS drive (IDIM-LS) and DaISy flexible robot arm (ARX/ARMAX)",
        "Janot et al. 2019 (EMPS); DaISy 96-009; issue: identification on real data"),
    "runtime-loop": (
        "._runtime_study", "RuntimeStudy",
        "Runtime: the thesis' controllers in the fixed-rate loop, supervised and logged",
        "Henriksson 2000, ch. 5-7 (controllers); forcekit.runtime"),
    "multibody-2d": (
        "._multibody_study", "MultibodyStudy",
        "Two dimensions on MuJoCo: task-space impedance control against the screen",
        "Henriksson 2000, ch. 8 (future work: more dimensions); forcekit.multibody"),
    "sampled-loop": (
        "._sampled_study", "SampledLoopStudy",
        "Certificates of the sampled loop beside the continuous ones",
        "Henriksson 2000, eqs. (5.8)-(5.9), (6.8); Ferrari-Trecate et al. 2002 "
        "(discrete piecewise affine systems)"),
    "friction-7.2": (
        "._friction_study", "FrictionStudy",
        "Friction (sec. 7.2): stiction and hysteresis, and why the arm does not return",
        "Henriksson 2000, sec. 7.2, Fig 7.3, Figs 6.4 and 6.7"),
    "safe-gains": (
        "._safe_gains_study", "SafeGainStudy",
        "Safe gains: (K, D) certified robustly for a range of walls (PI (5.9), observer (6.8))",
        "Henriksson 2000, sec. 5.4 (eq. (5.9)), sec. 6.3 (eq. (6.8)), Appendix B.4"),
    "integral-fig6.3": (
        "._integral_study", "IntegralActionStudy",
        "Fig 6.3 with integral action: a load-torque state in the observer",
        "Henriksson 2000, sec. 6.3 ('no integral action'), Fig 6.3; eqs. (5.5)-(5.6), (6.8)"),
    "passivity": (
        "._passivity_study", "PassivityStudy",
        "Passivity of every built-in law: stable against every passive environment?",
        "Colgate and Hogan 1988; Khalil 2002, Lemmas 6.2-6.3; Henriksson 2000, eqs. (5.8)-(5.9), (6.8)-(6.10)"),
    "reading-force-gain": (
        "._fidelity", "ForceGainReading",
        "Hypothesis, not a fit: Figs 6.4-6.6 with the constant force gain 0.07 = l1 + l3 of the "
        "K = 5 design (Fig C.4)",
        "Henriksson 2000, Figs 6.4-6.8, Fig C.4, sec. 6.3; eqs. (6.1)-(6.3), (6.8)-(6.9)"),
    "reading-fig6.9": (
        "._fidelity", "InnerLoopReading",
        "Hypothesis, not a fit: Fig 6.9 with the inner loop whose l_r is Fig C.8's 0.09 "
        "(the K = 8 design)",
        "Henriksson 2000, Fig 6.9, Fig C.8, sec. 6.4; eqs. (6.1)-(6.3), (6.10)"),
    "resolver-fig7.1-7.2": (
        "._chapter7", "ResolverStudy",
        "Resolver ripple (7.1): a2, b2 estimated, the differentiated position compensated (7.2)",
        "Henriksson 2000, sec. 7.1, eqs. (7.1)-(7.2), Figs 7.1-7.2"),
    "friction-fig7.3": (
        "._chapter7", "FrictionIdentificationStudy",
        "Friction (sec. 7.2) identified: break-away and stick levels, Coulomb and viscous terms",
        "Henriksson 2000, sec. 7.2, Fig 7.3, Fig 6.7"),
    # the three-joint arm: gravity hold, push test, Fig 5.4 on one axis, observers
    "arm-gravity-hold": (
        "._arm_studies", "ArmGravityHoldStudy",
        "The three-joint arm held by gravity compensation alone (zero commanded wrench)",
        "forcekit issue: force control of whole arms; Henriksson 2000, ch. 8 (full dynamics)"),
    "arm-push": (
        "._arm_studies", "ArmPushStudy",
        "Push-and-release test of the Cartesian impedance: the commanded stiffness per axis",
        "forcekit issue: force control of whole arms; Hogan 1985; Henriksson 2000, eq. (5.2)"),
    "arm-one-axis": (
        "._arm_studies", "ArmOneAxisStudy",
        "Fig 5.4 reduced to one axis of the arm: the equilibria (5.5)-(5.6) at the board",
        "Henriksson 2000, eqs. (5.5)-(5.6), Fig 5.4; forcekit.multibody"),
    "arm-observers": (
        "._arm_observers", "ArmObserversStudy",
        "Observers on the three-joint arm: velocity errors, and the push and hold checks per source",
        "Henriksson 2000, sec. 6.3, eq. (4.7); forcekit issue: force control of whole arms"),
    # wrench sensing: the pen's load identified, the tool swept (issue 11, tool gravity)
    "arm-tool-gravity": (
        "._tool_gravity_study", "ToolGravityStudy",
        "Tool gravity compensation: the pen's load identified, the tool swept through its range",
        "Kubus, Kroger & Wahl 2008 (static load identification); issue 11 done-when "
        "(0.05 N / 0.005 N m)"),
    # the circle on the tilted whiteboard: four task-space laws, three tilts (circle studies)
    **{f"circle-{_law}-{_tilt}deg": (
        "._circle_study", f"circle_{_law}_{_tilt}deg",
        f"The circle on the whiteboard tilted {_tilt} deg: {_what} (Figs 5.6-5.8 in three dimensions)",
        "Henriksson 2000, Figs 5.6-5.8 and ch. 8 (the tilted screen; force control in several dimensions)")
       for _law, _what in (("impedance", "Cartesian impedance with force feedback"),
                           ("direct", "direct force control"), ("hybrid", "hybrid force/position control"),
                           ("parallel", "parallel force/position control"))
       for _tilt in (0, 5, 10)},
}
#: the studies that take more than `forcekit reproduce`, listed so without loading them
#: (tests/test_cli_startup.py checks them against each study's own ``commands``)
STUDY_COMMANDS: dict[str, tuple[str, ...]] = {
    **{name: ("reproduce", "simulate", "run") for name in STUDIES if name.startswith("circle-")},
    **{name: ("reproduce", "simulate") for name in ("arm-gravity-hold", "arm-push", "arm-one-axis",
                                                   "arm-observers", "arm-tool-gravity")},
}
for _name, (_module, _factory, _title, _source) in STUDIES.items():
    register_scenario(_name, _Study(_module, _factory, _title, _source,
                                    STUDY_COMMANDS.get(_name, ("reproduce",))), replace=True)


__getattr__, __dir__ = lazy_attributes(__name__, _LAZY, globals())
