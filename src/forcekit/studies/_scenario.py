"""The thesis' case studies as data: scenario files, their runs and their checks.

A scenario is a TOML file in the ``scenarios/`` directory (registered under its
file stem, ``fig5.4.toml`` -> ``"fig5.4"``) or anywhere else (loaded by path)::

    [scenario]    name, title, duration (s); optional: source (a citation; required of
                  the built-in scenarios only), notes (what is assumed
                  and what is not reproduced, shown in the report), plot_until (s, the
                  figure's time axis), x0 = [phi1, w1, phi2, w2] (initial state,
                  default at rest at 0), dt (internal simulation step, s)
    [model]       preset = "irb2000_joint1", or file = "model.toml" (a model file as
                  written by ``forcekit identify --out``; relative to the scenario)
    [plant]       optional, as [model]: the joint the runs meet when it is not the
                  model the observer-based laws are designed on (an identified model
                  run on the true joint); default [model]
    [contact]     ContactSpring fields: k (N/rad), damping (N s/rad), lever_arm (m,
                  default 0.006: the contact pushes the arm back), or
                  measuring_only = true for a spring the plant does not feel (the
                  analysis model of (5.8)-(5.9); say why in the notes); load_gain is
                  the deprecated name of lever_arm  (omit the table: free motion)
    [surface]     position = <signal>
    [reference]   value = <signal>
    [external_force]  value = <signal> (N, on the end effector, positive like the
                  contact force; needs a [contact] for its lever_arm), or the
                  signal table itself ({type = "steps", ...} keys in the table)
    [controller]  type = "impedance" | "compliance" | "direct-force", then the
                  fields of that controller class; or type = "observer-impedance" |
                  "observer-compliance" | "observer-direct-force", then the design
                  keys K, D, R, q3, q4, observer, Ts and the law's fields (see
                  :mod:`forcekit.studies._scenario_controllers`)
    [sensors.position], [sensors.force]   PositionSensor / ForceSensor fields
    [figure]      panels = ["position", "velocity", "force"] (names from
                  :data:`forcekit.studies.PANELS`), title (optional); the outcome
                  carries the figure as a FigureSpec, drawn by the report
    [[runs]]      label, controller = {...}, and optionally reference, surface,
                  contact, external_force, duration
    [[checks]]    id, run, quantity, thesis with rtol and/or atol -- or bound
                  (pass iff value <= bound) and/or minimum (pass iff value >=
                  minimum) -- and source; a metric's options: after (s, windowed
                  metrics), at (s, a time), step (an interval of a stepped
                  reference, 0 = the start), other (a second run); its status:
                  "reproduced" (default), "assumption" (with assumption = "..."),
                  "consistency" (an internal consistency, not a thesis number,
                  with reason = "...") or "not-reproduced" (with reason = "...")

A scenario's ``name`` (and a run's ``label``) name output files: a name is
letters, digits and ``. _ + -``, starting with a letter or digit; a label has
no path separator or control character.

A ``<signal>`` is a number or a table ``{type = "constant", value}``,
``{type = "sinusoid", mean, amplitude, period, phase, start}``,
``{type = "steps", initial, times, values}`` or ``{type = "table", times, values}``.
A run's ``controller`` is merged over ``[controller]`` when it names no ``type``
or the same one; another ``type`` replaces it.  A run's ``contact`` is merged over
``[contact]``; its ``reference``/``surface``/``external_force`` (a signal, or
``{value = ..}`` / ``{position = ..}`` / ``{value = ..}``) and ``duration``
replace the scenario's.

Python-defined scenarios join through :func:`register_scenario`: anything with
``name``, ``title``, ``source`` and ``run(progress=None) -> ScenarioOutcome``.

References
----------
Henriksson 2000, sec. 5.5 and ch. 6 (the case studies), eqs. (5.5)-(5.6)
(equilibrium), (6.1)-(6.3) and (6.8)-(6.10) (observer-based laws).
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .._core.io import read_toml
from .._core.errors import ParameterError, ScenarioError
from ..control import Controller, ObserverDirectForceController, ObserverImpedanceController
from ..models import (ContactSpring, ForceSensor, JointFriction, PositionSensor, TwoMassJoint,
                      irb2000_joint1)
from ..signals import Constant, Signal, Steps
from ._figure_specs import DEFAULT_PANELS, PANELS, FigureSpec
from ._metrics import METRICS, Metric
from ._predictions import predicted as _predicted
from ._registry import _REGISTERED, FILE_COMMANDS, scenario_directory, validate_name  # noqa: F401
from ..simulation import SimulationResult, World
from ._scenario_controllers import (ALL_CONTROLLER_TYPES, CONTROLLER_TYPES,  # noqa: F401
                                    OBSERVER_CONTROLLER_TYPES, parse_controller)
from ._scenario_fields import (SIGNAL_TYPES, _build, _fail, _integer, _is_zero,  # noqa: F401
                               _keyed, _missing, _number, _only_keys, _renamed_key, _run_signal,
                               _signal, _table, _text)

__all__ = ["Scenario", "RunSpec", "CheckSpec", "ScenarioOutcome", "RunOutcome", "CheckResult",
           "Metric", "METRICS", "STATUSES", "within_tolerance"]

MODEL_PRESETS: dict[str, Callable[[], TwoMassJoint]] = {"irb2000_joint1": irb2000_joint1}
_TOP_KEYS = {"scenario", "model", "plant", "contact", "surface", "reference", "external_force", "controller",
             "sensors", "friction", "figure", "runs", "checks"}
_RUN_KEYS = {"label", "controller", "reference", "surface", "contact", "external_force", "duration"}
_CHECK_KEYS = {"id", "run", "quantity", "thesis", "rtol", "atol", "bound", "minimum", "after", "at",
               "step", "other", "source", "status", "assumption", "reason"}
STATUSES = ("reproduced", "assumption", "consistency", "not-reproduced", "skipped")
"""How a check relates to the thesis.

* ``reproduced``: the thesis' number or claim, reproduced as it stands;
* ``assumption``: reproduced under a stated assumption (``assumption``);
* ``consistency``: an internal consistency of forcekit (a simulation against its
  own model, two computations of one thing), not a thesis number (``reason``);
* ``not-reproduced``: the thesis' number or claim is not reproduced (``reason``);
  the comparison is expected to fail, and one that passes is a failure (the
  declaration is out of date);
* ``skipped``: not evaluated (``reason``, e.g. the measured data are absent).
"""
_NO_FORCE = Constant(0.0)
_CONTACT_KEYS = ("k", "damping", "lever_arm", "measuring_only")  # and load_gain, deprecated


# --- values ------------------------------------------------------------------

@dataclass(frozen=True)
class RunSpec:
    """One simulation of a scenario: a controller and the conditions it meets.

    ``design`` holds the design keys an observer-based controller was made from
    (None for the chapter-5 laws); ``model`` is the plant (needed to predict the
    stationary point of observer-based loops).  ``position_sensor``,
    ``force_sensor``, ``x0``, ``dt`` and ``friction`` are the scenario's; with
    the plant, the run's contact, surface and external force they make
    :attr:`world`, the :class:`~forcekit.simulation.World` the run simulates.
    """

    label: str
    controller_type: str
    controller: Controller
    reference: Signal
    surface: Signal
    contact: ContactSpring | None
    duration: float
    external_force: Signal = _NO_FORCE
    design: dict[str, Any] | None = None
    model: TwoMassJoint | None = None
    position_sensor: PositionSensor = field(default_factory=PositionSensor)
    force_sensor: ForceSensor = field(default_factory=ForceSensor)
    x0: tuple[float, ...] | None = None
    dt: float | None = None
    friction: JointFriction | None = None

    @functools.cached_property
    def world(self) -> World:
        """The World this run simulates: the plant and what it meets, built once."""
        if self.model is None:
            raise ParameterError(f"RunSpec {self.label!r}: model = None: expected the plant to build its World")
        return World(self.model, contact=self.contact, surface=self.surface, friction=self.friction,
                     position_sensor=self.position_sensor, force_sensor=self.force_sensor,
                     external_force=self.external_force, dt=self.dt, x0=self.x0)

    @property
    def params(self) -> dict[str, Any]:
        """The controller type and every field of the controller.

        For observer-based laws: the design keys, the law's fields and the
        designed gains L (Nm per state unit), c (Nm/N) and lr (Nm/rad).
        """
        ctrl = self.controller
        fields = {f.name: getattr(ctrl, f.name) for f in dataclasses.fields(ctrl)
                  if f.name not in ("feedback", "observer")}
        if self.design is None:
            return {"type": self.controller_type, **fields}
        derived: dict[str, Any] = {"L": [float(x) for x in ctrl.feedback.L]}
        derived.update(ctrl.designed_gains())
        return {"type": self.controller_type, **self.design, **fields, **derived}

    def predicted(self) -> dict[str, Any] | None:
        """The stationary point the run should end at (see :mod:`._predictions`).

        Chapter-5 impedance against a constant surface with a constant reference:
        ``{"x_inf", "F_inf"}`` of eqs. (5.5)-(5.6).  Observer-based laws: the
        closed-loop stationary point under the same keys, with ``nominal``
        (5.5)-(5.6) values for impedance control and, for stepped signals, the
        stationary point of every interval (``levels``).  None otherwise.
        """
        return _predicted(self)


@dataclass(frozen=True)
class CheckSpec:
    """A reproduced quantity of one run compared with the thesis (or bounded).

    ``at``, ``step`` and ``other`` are the metric's options (a time, an interval
    index of a stepped reference, a second run's label).
    """

    id: str
    run: str
    quantity: str
    thesis: float | None
    tolerance: dict[str, float]
    after: float | None
    source: str
    at: float | None = None
    step: int | None = None
    other: str | None = None
    status: str = "reproduced"
    assumption: str = ""
    reason: str = ""
    unit: str = ""

    def passes(self, value: float) -> bool:
        """``|value - thesis| <= atol + rtol |thesis|``, or ``value <= bound`` and/or
        ``value >= min``; NaN fails."""
        return within_tolerance(value, self.thesis, self.tolerance)


def within_tolerance(value: float, thesis: float | None, tolerance: Mapping[str, float]) -> bool:
    """Whether ``value`` meets ``tolerance``: ``{"rtol", "atol"}`` about ``thesis``,
    an upper ``"bound"`` and/or a lower ``"min"`` (and ``"max"``); NaN never does."""
    if not math.isfinite(value):
        return False
    if "bound" in tolerance and not value <= tolerance["bound"]:
        return False
    if "max" in tolerance and not value <= tolerance["max"]:
        return False
    if "min" in tolerance and not value >= tolerance["min"]:
        return False
    if thesis is not None and ("rtol" in tolerance or "atol" in tolerance):
        allowed = tolerance.get("atol", 0.0) + tolerance.get("rtol", 0.0) * abs(thesis)
        return abs(value - thesis) <= allowed
    return True


def validate_label(origin: str, path: str, value: str) -> str:
    """A run label: any text without a path separator or control character, not '.' or '..'."""
    if (any(ch in value for ch in "/\\") or any(ord(ch) < 32 or ord(ch) == 127 for ch in value)
            or value.strip() in (".", "..")):
        raise _fail(origin, path, value, "a label without / or \\ or control characters "
                    "(labels name output files)")
    return value


@dataclass(frozen=True, eq=False)
class RunOutcome:
    """A simulated run: its label, controller parameters, signals and predicted equilibrium.

    ``controller`` is the controller that made the run (for replaying its
    internal states, e.g. an observer's estimate), when known.  ``metrics``
    holds the run's named scalar metrics (a study's, e.g. the circle studies'
    ``normal_force_rms_error_N``; name -> number, units in the names), empty
    for the scenario files' runs; the outcome is frozen, so the study builds the
    dict once and does not change it after.
    """

    label: str
    params: dict[str, Any]
    result: SimulationResult
    predicted: dict[str, Any] | None
    controller: Controller | None = None
    metrics: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class CheckResult:
    """A check evaluated on a run's result."""

    id: str
    scenario: str
    quantity: str
    value: float
    thesis: float | None
    tolerance: dict[str, float]
    passed: bool
    source: str
    run: str = ""
    after: float | None = None
    at: float | None = None
    step: int | None = None
    other: str | None = None
    unit: str = ""
    status: str = "reproduced"
    assumption: str = ""
    reason: str = ""

    def __post_init__(self) -> None:
        if self.status not in STATUSES:
            raise ScenarioError(f"check {self.id!r}: status = {self.status!r}: expected one of "
                                f"{', '.join(STATUSES)}")
        if self.status == "assumption" and not self.assumption.strip():
            raise ScenarioError(f"check {self.id!r}: status 'assumption' needs the assumption stated")
        if self.status in ("consistency", "not-reproduced", "skipped") and not self.reason.strip():
            raise ScenarioError(f"check {self.id!r}: status {self.status!r} needs a reason")

    @property
    def outcome(self) -> str:
        """'pass', 'fail', 'not reproduced' or 'skipped'.

        A declared not-reproduced check is 'not reproduced' while its comparison
        fails and 'fail' once it passes (its declaration is then out of date).
        """
        if self.status == "skipped":
            return "skipped"
        if self.status == "not-reproduced":
            return "fail" if self.passed else "not reproduced"
        return "pass" if self.passed else "fail"

    @property
    def failed(self) -> bool:
        return self.outcome == "fail"

    @classmethod
    def skipped(cls, id: str, scenario: str, quantity: str, reason: str, *, run: str = "",
                source: str = "", unit: str = "", tolerance: Mapping[str, float] | None = None,
                thesis: float | None = None) -> CheckResult:
        """A check that could not be evaluated, and why (e.g. its data are missing)."""
        return cls(id, scenario, quantity, math.nan, thesis, dict(tolerance or {}), False, source,
                   run, unit=unit, status="skipped", reason=reason)


@dataclass(frozen=True, eq=False)
class ScenarioOutcome:
    """Everything a scenario produced: runs, evaluated checks and what its figures show.

    ``figures`` holds :class:`~forcekit.studies.FigureSpec` values (file stem,
    kind, data); :func:`forcekit.report.draw_figure` draws one, so nothing is
    plotted (and matplotlib is not imported) unless asked.
    """

    name: str
    title: str
    source: str
    runs: tuple[RunOutcome, ...]
    checks: tuple[CheckResult, ...]
    figures: tuple[FigureSpec, ...] = ()
    notes: str = ""

    @property
    def passed(self) -> bool:
        """True iff no check fails (declared not-reproduced and skipped checks do not)."""
        return not any(c.failed for c in self.checks)


# --- the scenario -------------------------------------------------------------

@dataclass(frozen=True, eq=False)
class Scenario:
    """A case study read from a TOML file: runs to simulate and checks to evaluate.

    Build with :meth:`from_file` (or :func:`load_scenario`); bad input raises
    :class:`~forcekit.ScenarioError` naming the file, the key path, the value and
    what was expected.
    """

    name: str
    title: str
    source: str
    duration: float
    model: TwoMassJoint
    runs: tuple[RunSpec, ...]
    checks: tuple[CheckSpec, ...] = ()
    plot_until: float | None = None
    panels: tuple[str, ...] = DEFAULT_PANELS
    figure_title: str | None = None
    position_sensor: PositionSensor = field(default_factory=PositionSensor)
    force_sensor: ForceSensor = field(default_factory=ForceSensor)
    notes: str = ""
    x0: tuple[float, ...] | None = None
    dt: float | None = None
    path: Path | None = None
    friction: JointFriction | None = None

    #: The commands that take a scenario file (see :func:`scenario_commands`).
    commands = FILE_COMMANDS

    @property
    def run_count(self) -> int:
        """Number of simulations :meth:`run` makes (for progress bars)."""
        return len(self.runs)

    @classmethod
    def from_file(cls, path: str | Path) -> Scenario:
        """Read and validate a scenario TOML file."""
        path = Path(path)
        data = read_toml(path, "scenario")
        return cls.from_mapping(data, origin=str(path), default_name=path.stem, path=path)

    @classmethod
    def from_mapping(cls, data: Mapping[str, Any], *, origin: str = "<scenario>",
                     default_name: str | None = None, path: Path | None = None) -> Scenario:
        """Validate a parsed scenario (the tables of the TOML file)."""
        _only_keys(origin, data, "", _TOP_KEYS)
        head = _table(origin, data, "scenario", "scenario", required=True)
        _only_keys(origin, head, "scenario",
                   {"name", "title", "source", "duration", "plot_until", "x0", "dt", "notes"})
        name = validate_name(origin, "scenario.name" if "name" in head else
                             "scenario.name (from the file name)",
                             _text(origin, head, "name", "scenario.name", default=default_name))
        duration = _number(origin, head, "duration", "scenario.duration", positive=True)
        plot_until = (_number(origin, head, "plot_until", "scenario.plot_until", positive=True)
                      if "plot_until" in head else None)

        model = _joint_table(origin, data, "model", path)
        # the robot the runs meet, when it is not the model the laws are designed on
        plant = _joint_table(origin, data, "plant", path) if "plant" in data else model

        contact_table = _table(origin, data, "contact", "contact")
        base_contact = (_renamed_key(origin, _keyed(contact_table, "contact"), "load_gain", "lever_arm",
                                     "contact") if contact_table is not None else None)
        surface_table = _table(origin, data, "surface", "surface") or {}
        _only_keys(origin, surface_table, "surface", {"position"})
        surface = _signal(origin, surface_table.get("position", math.inf), "surface.position",
                          allow_inf=True)
        reference_table = _table(origin, data, "reference", "reference") or {}
        _only_keys(origin, reference_table, "reference", {"value"})
        reference = _signal(origin, reference_table.get("value", 0.0), "reference.value")
        external_force = (_run_signal(origin, data["external_force"], "external_force", "value", False)
                          if "external_force" in data else _NO_FORCE)

        controller_table = _table(origin, data, "controller", "controller") or {}
        base_type = controller_table.get("type")
        if base_type is not None and (not isinstance(base_type, str)
                                      or base_type not in ALL_CONTROLLER_TYPES):
            raise _fail(origin, "controller.type", base_type, f"one of {', '.join(ALL_CONTROLLER_TYPES)}")
        base_controller = _keyed(controller_table, "controller", skip=("type",))

        run_tables = data.get("runs", [{"label": name, "controller": {}}])
        if not isinstance(run_tables, list) or not run_tables:
            raise _fail(origin, "runs", run_tables, "an array of tables [[runs]] with one or more runs")
        runs: list[RunSpec] = []
        for i, run in enumerate(run_tables):
            p = f"runs[{i}]"
            if not isinstance(run, dict):
                raise _fail(origin, p, run, "a table")
            _only_keys(origin, run, p, _RUN_KEYS)
            label = validate_label(origin, f"{p}.label", _text(origin, run, "label", f"{p}.label"))
            if any(r.label == label for r in runs):
                raise _fail(origin, f"{p}.label", label, "a label no other run has")
            parsed = parse_controller(origin, base_type, base_controller, run.get("controller", {}),
                                      f"{p}.controller", model)   # designed on [model]
            contact = None
            if base_contact is not None or "contact" in run:
                own = _renamed_key(origin, _keyed(_table(origin, run, "contact", f"{p}.contact") or {},
                                                  f"{p}.contact"), "load_gain", "lever_arm", f"{p}.contact")
                base = dict(base_contact or {})
                for said, other in (("measuring_only", "lever_arm"), ("lever_arm", "measuring_only")):
                    if said in own and other not in own:
                        base.pop(other, None)  # the run's own choice replaces the scenario's
                contact = _contact(origin, {**base, **own})
            force = (_run_signal(origin, run["external_force"], f"{p}.external_force", "value", False)
                     if "external_force" in run else external_force)
            if contact is None and not _is_zero(force):
                where = f"{p}.external_force" if "external_force" in run else "external_force"
                raise ScenarioError(
                    f"{origin}: {where}: an external force needs a [contact] table (its lever_arm "
                    "says how the force reaches the arm; leave [surface] out for no surface)")
            runs.append(RunSpec(
                label=label, controller_type=parsed.kind, controller=parsed.controller,
                reference=(_run_signal(origin, run["reference"], f"{p}.reference", "value", False)
                           if "reference" in run else reference),
                surface=(_run_signal(origin, run["surface"], f"{p}.surface", "position", True)
                         if "surface" in run else surface),
                contact=contact,
                duration=(_number(origin, run, "duration", f"{p}.duration", positive=True)
                          if "duration" in run else duration),
                external_force=force, design=parsed.design, model=plant,
            ))
        sensors = _table(origin, data, "sensors", "sensors") or {}
        _only_keys(origin, sensors, "sensors", {"position", "force"})
        position_sensor = _build(origin, PositionSensor, _keyed(
            _table(origin, sensors, "position", "sensors.position") or {}, "sensors.position"),
            "sensors.position")
        force_sensor = _build(origin, ForceSensor, _keyed(
            _table(origin, sensors, "force", "sensors.force") or {}, "sensors.force"), "sensors.force")
        friction_table = _table(origin, data, "friction", "friction")
        friction = (_build(origin, JointFriction, _keyed(friction_table, "friction"), "friction")
                    if friction_table is not None else None)
        panels, figure_title = _figure_table(origin, data)
        x0 = _initial_state(origin, head)
        dt = _number(origin, head, "dt", "scenario.dt", positive=True) if "dt" in head else None
        runs = [_with_world(origin, f"runs[{i}]", dataclasses.replace(
                    spec, position_sensor=position_sensor, force_sensor=force_sensor, x0=x0, dt=dt,
                    friction=friction)) for i, spec in enumerate(runs)]
        return cls(
            name=name, title=_text(origin, head, "title", "scenario.title"),
            source=_source(origin, head, path), duration=duration,
            model=plant, runs=tuple(runs),
            checks=_checks(origin, data, runs), plot_until=plot_until, panels=panels,
            figure_title=figure_title, position_sensor=position_sensor, force_sensor=force_sensor,
            x0=x0, dt=dt, path=path, friction=friction,
            notes=" ".join(_text(origin, head, "notes", "scenario.notes").split()) if "notes" in head else "",
        )

    def world(self, spec: RunSpec) -> dict[str, Any]:
        """What a run's robot meets, as the keywords of the older form of :func:`simulate`
        and of :class:`~forcekit.runtime.SimulatedJoint` (with ``self.model``): contact,
        surface, initial state, sensors, external force, internal step and friction.
        ``spec.world`` is the same as one :class:`~forcekit.simulation.World`."""
        w = spec.world
        return dict(contact=w.contact, surface=w.surface, x0=w.x0,
                    position_sensor=w.position_sensor, force_sensor=w.force_sensor,
                    external_force=w.external_force, dt=w.dt, friction=w.friction)

    def run(self, progress: Callable[[int], Any] | None = None) -> ScenarioOutcome:
        """Simulate every run and evaluate the checks.

        Parameters
        ----------
        progress : callable, optional
            Called with 1 after each finished run.
        """
        from ..simulation import simulate   # the compiled engine loads here, not with the schema

        outcomes: list[RunOutcome] = []
        for spec in self.runs:
            result = simulate(
                spec.world, spec.controller, duration=spec.duration, reference=spec.reference,
                meta={"scenario": self.name, "run": spec.label, "params": spec.params,
                      "reference_unit": spec.controller.reference_unit},
            )
            outcomes.append(RunOutcome(spec.label, spec.params, result, spec.predicted(),
                                       controller=spec.controller))
            if progress is not None:
                progress(1)
        by_label = {o.label: (s, o) for s, o in zip(self.runs, outcomes)}
        checks = []
        for c in self.checks:
            spec, outcome = by_label[c.run]
            other = None
            if c.other is not None:
                other_spec, other_outcome = by_label[c.other]
                other = (other_spec, other_outcome.result)
            value = METRICS[c.quantity].evaluate(spec, outcome.result, after=c.after, at=c.at,
                                                 step=c.step, other=other)
            checks.append(CheckResult(c.id, self.name, c.quantity, value, c.thesis, dict(c.tolerance),
                                      c.passes(value), c.source, c.run, c.after, c.at, c.step, c.other,
                                      unit=c.unit, status=c.status, assumption=c.assumption,
                                      reason=c.reason))
        runs = tuple(outcomes)
        return ScenarioOutcome(self.name, self.title, self.source, runs, tuple(checks),
                               figures=(self.figure(runs),), notes=self.notes)

    def figure(self, runs: tuple[RunOutcome, ...]) -> FigureSpec:
        """The scenario's figure of ``runs``: its ``[figure]`` panels over time (the report draws it)."""
        return FigureSpec(self.name, "runs", {"runs": runs, "panels": self.panels,
                                              "title": self.figure_title or self.title,
                                              "plot_until": self.plot_until})


def _joint_table(origin: str, data: Mapping[str, Any], key: str, path: Path | None) -> TwoMassJoint:
    """The joint of ``[model]`` or ``[plant]``: a preset, or a model file relative to the scenario."""
    table = _table(origin, data, key, key, required=True)
    _only_keys(origin, table, key, {"preset", "file"})
    if "file" in table:
        # a model file (as `forcekit identify --out` writes), relative to the scenario
        from ..models import load_model

        if "preset" in table:
            raise _fail(origin, key, dict(table), "either preset or file, not both")
        model_path = Path(_text(origin, table, "file", f"{key}.file"))
        if not model_path.is_absolute() and path is not None:
            model_path = Path(path).parent / model_path
        return load_model(model_path)
    preset = _text(origin, table, "preset", f"{key}.preset")
    if preset not in MODEL_PRESETS:
        raise _fail(origin, f"{key}.preset", preset, f"one of {', '.join(MODEL_PRESETS)}")
    return MODEL_PRESETS[preset]()


def _with_world(origin: str, where: str, spec: RunSpec) -> RunSpec:
    """The run, its World built (once) and checked now, so a bad file fails as it is read."""
    try:
        spec.world  # noqa: B018 - builds and caches the World
    except ParameterError as exc:
        raise ScenarioError(f"{origin}: {where}: {exc}") from None
    return spec


def _contact(origin: str, fields: dict[str, tuple[Any, str]]) -> ContactSpring:
    """The run's ContactSpring; ``measuring_only = true`` is the explicit lever_arm = 0."""
    fields = dict(fields)
    for name, (value, where) in fields.items():
        if name not in _CONTACT_KEYS:
            raise ScenarioError(f"{origin}: unknown key {where} = {value!r}: expected one of "
                                f"{', '.join(_CONTACT_KEYS)}")
    if "measuring_only" in fields:
        flag, where = fields.pop("measuring_only")
        if not isinstance(flag, bool):
            raise _fail(origin, where, flag, "true or false")
        if "lever_arm" in fields and (fields["lever_arm"][0] == 0) != flag:
            value, at = fields["lever_arm"]
            raise _fail(origin, at, value,
                        "no lever_arm with measuring_only = true (the force does not act on the arm)"
                        if flag else "a lever_arm > 0 with measuring_only = false")
        if flag:
            fields["lever_arm"] = (0.0, where)
    return _build(origin, ContactSpring, fields, "contact")


def _source(origin: str, head: Mapping, path: Path | None) -> str:
    """The citation: required of the built-in scenarios, optional in a user's file."""
    if "source" in head or _is_builtin(path):
        return _text(origin, head, "source", "scenario.source")
    return ""


def _is_builtin(path: Path | None) -> bool:
    if path is None:
        return False
    try:
        return Path(path).resolve().parent == scenario_directory().resolve()
    except OSError:
        return False


def _initial_state(origin: str, head: Mapping) -> tuple[float, ...] | None:
    x0 = head.get("x0")
    if x0 is None:
        return None
    if not isinstance(x0, list) or len(x0) != 4:
        raise _fail(origin, "scenario.x0", x0, "4 numbers [phi1, w1, phi2, w2]")
    return tuple(_number(origin, dict(enumerate(x0)), i, f"scenario.x0[{i}]") for i in range(4))


def _figure_table(origin: str, data: Mapping) -> tuple[tuple[str, ...], str | None]:
    table = _table(origin, data, "figure", "figure") or {}
    _only_keys(origin, table, "figure", {"panels", "title"})
    panels = table.get("panels", list(DEFAULT_PANELS))
    if not isinstance(panels, list) or not panels:
        raise _fail(origin, "figure.panels", panels, f"a non-empty list of {', '.join(PANELS)}")
    for i, panel in enumerate(panels):
        if panel not in PANELS:
            raise _fail(origin, f"figure.panels[{i}]", panel, f"one of {', '.join(PANELS)}")
    title = _text(origin, table, "title", "figure.title") if "title" in table else None
    return tuple(panels), title


def _interval_count(run: RunSpec) -> int:
    """Intervals of constant reference within the run (1 + the steps that change it)."""
    ref = run.reference
    if not isinstance(ref, Steps):
        return 1
    times = [t for t in ref.times if 0.0 < t <= run.duration]
    levels = ref.value(np.array([0.0, *times]))
    return 1 + int(np.count_nonzero(np.diff(levels) != 0))


def _options(origin: str, chk: Mapping, p: str, metric: Metric, quantity: str, run: RunSpec,
             by_label: Mapping[str, RunSpec]) -> tuple[float | None, float | None, int | None, str | None]:
    """The metric's options of a check: (after, at, step, other), each validated."""
    after = at = step = other = None
    label = run.label
    if metric.needs_after:
        after = _number(origin, chk, "after", f"{p}.after", minimum=0.0)
        if after >= run.duration:
            raise _fail(origin, f"{p}.after", after,
                        f"a time before the end of run {label!r} ({run.duration:g} s)")
    elif "after" in chk:
        raise _fail(origin, f"{p}.after", chk["after"], f"nothing: {quantity} takes no time window")
    if metric.needs_at:
        at = _number(origin, chk, "at", f"{p}.at", minimum=0.0)
        if at > run.duration:
            raise _fail(origin, f"{p}.at", at, f"a time within run {label!r} (0 to {run.duration:g} s)")
    elif "at" in chk:
        raise _fail(origin, f"{p}.at", chk["at"], f"nothing: {quantity} takes no time")
    if metric.takes_step:
        if "step" in chk:
            step = _integer(origin, chk, "step", f"{p}.step", minimum=0)
            count = _interval_count(run)
            if step >= count:
                raise _fail(origin, f"{p}.step", step,
                            f"an interval of the reference of run {label!r}: 0 to {count - 1}")
    elif "step" in chk:
        raise _fail(origin, f"{p}.step", chk["step"], f"nothing: {quantity} takes no step")
    if metric.needs_other:
        other = _text(origin, chk, "other", f"{p}.other")
        if other not in by_label or other == label:
            raise _fail(origin, f"{p}.other", other, "the label of another run: one of "
                        f"{', '.join(repr(x) for x in by_label if x != label)}")
        problem = metric.suits(by_label[other])
        if problem:
            raise ScenarioError(f"{origin}: {p}.other = {other!r}: {quantity} {problem}")
        if at is not None and at > by_label[other].duration:
            raise _fail(origin, f"{p}.at", at, f"a time within run {other!r} too")
    elif "other" in chk:
        raise _fail(origin, f"{p}.other", chk["other"], f"nothing: {quantity} takes no second run")
    return after, at, step, other


def _checks(origin: str, data: Mapping, runs: list[RunSpec]) -> tuple[CheckSpec, ...]:
    tables = data.get("checks", [])
    if not isinstance(tables, list):
        raise _fail(origin, "checks", tables, "an array of tables [[checks]]")
    by_label = {r.label: r for r in runs}
    checks: list[CheckSpec] = []
    for j, chk in enumerate(tables):
        p = f"checks[{j}]"
        if not isinstance(chk, dict):
            raise _fail(origin, p, chk, "a table")
        _only_keys(origin, chk, p, _CHECK_KEYS)
        cid = _text(origin, chk, "id", f"{p}.id")
        if any(c.id == cid for c in checks):
            raise _fail(origin, f"{p}.id", cid, "an id no other check has")
        label = _text(origin, chk, "run", f"{p}.run")
        if label not in by_label:
            raise _fail(origin, f"{p}.run", label,
                        f"the label of a run: one of {', '.join(map(repr, by_label))}")
        quantity = _text(origin, chk, "quantity", f"{p}.quantity")
        if quantity not in METRICS:
            raise _fail(origin, f"{p}.quantity", quantity, f"one of {', '.join(METRICS)}")
        metric = METRICS[quantity]
        problem = metric.suits(by_label[label])
        if problem:
            raise ScenarioError(f"{origin}: {p}.quantity = {quantity!r}: {problem}")
        thesis = _number(origin, chk, "thesis", f"{p}.thesis") if "thesis" in chk else None
        tolerance = {k: _number(origin, chk, k, f"{p}.{k}", minimum=0.0)
                     for k in ("rtol", "atol") if k in chk}
        bounds = {name: _number(origin, chk, key, f"{p}.{key}")
                  for key, name in (("bound", "bound"), ("minimum", "min")) if key in chk}
        if bounds:
            if thesis is not None or tolerance:
                key = "bound" if "bound" in chk else "minimum"
                raise _fail(origin, f"{p}.{key}", chk[key],
                            "either a thesis value with rtol/atol, or bound and/or minimum alone")
            if "bound" in bounds and "min" in bounds and bounds["min"] > bounds["bound"]:
                raise _fail(origin, f"{p}.minimum", chk["minimum"], f"at most bound = {chk['bound']!r}")
            tolerance.update(bounds)
        elif thesis is None:
            raise _missing(origin, f"{p}.thesis", "a number (with rtol or atol), or a bound or minimum")
        elif not tolerance:
            raise _missing(origin, f"{p}.rtol", "rtol and/or atol for the thesis value")
        after, at, step, other = _options(origin, chk, p, metric, quantity, by_label[label], by_label)
        source = chk.get("source", "")
        if not isinstance(source, str):
            raise _fail(origin, f"{p}.source", source, "a string")
        status, assumption, reason = _status(origin, chk, p)
        checks.append(CheckSpec(cid, label, quantity, thesis, tolerance, after, source, at, step, other,
                                status, assumption, reason, metric.unit))
    return tuple(checks)


def _status(origin: str, chk: Mapping, p: str) -> tuple[str, str, str]:
    """(status, assumption, reason) of a check table: each status with the text it needs."""
    status = chk.get("status", "reproduced")
    declared = tuple(s for s in STATUSES if s != "skipped")
    if not isinstance(status, str) or status not in declared:
        raise _fail(origin, f"{p}.status", status, f"one of {', '.join(declared)}")
    needs = {"assumption": "assumption", "consistency": "reason", "not-reproduced": "reason"}.get(status)
    for key in ("assumption", "reason"):
        if key in chk and key != needs:
            raise _fail(origin, f"{p}.{key}", chk[key], "nothing: status = "
                        f"{status!r} takes {'no text' if needs is None else needs + ' only'}")
    if needs is not None and needs not in chk:
        raise _missing(origin, f"{p}.{needs}", f"a string: status = {status!r} states its {needs}")
    text = " ".join(_text(origin, chk, needs, f"{p}.{needs}").split()) if needs else ""
    return status, text if needs == "assumption" else "", text if needs == "reason" else ""


