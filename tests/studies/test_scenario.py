"""Scenario files: loading, merge semantics, bad input, metrics, and fig5.4's numbers.

Published numbers: Henriksson 2000, sec. 5.5 / Fig 5.4 with eqs. (5.5)-(5.6):
x_inf = (K xr + k xc) / (K + k) and F_inf = K (xr - x_inf) for xr = 10, xc = 7,
k = 5 give x_inf = 8.5 rad, F_inf = 7.5 N (K = 5) and 7.5 rad, 2.5 N (K = 1).
"""

from __future__ import annotations

import math
import textwrap

import numpy as np
import pytest

from forcekit import ForcekitError, ScenarioError
from forcekit.control import DirectForceController, ImpedanceController
from forcekit.models import ContactSpring
from forcekit.signals import Constant, Sinusoid, Steps, Table
from forcekit.simulation import SimulationResult
from forcekit.studies import METRICS, CheckSpec, Scenario, ScenarioOutcome, list_scenarios, load_scenario, register_scenario
from forcekit.studies import _scenario

BASE = """
[scenario]
name = "tiny"
title = "A tiny scenario"
source = "test"
duration = 0.2

[model]
preset = "irb2000_joint1"

[contact]
k = 5.0
lever_arm = 0.014

[surface]
position = 7.0

[reference]
value = 10.0

[controller]
type = "impedance"
Kc = 0.02
Ti = 2.0

[[runs]]
label = "a"
controller = { K = 5.0, D = 1.0 }

[[runs]]
label = "b"
controller = { K = 1.0, D = 0.5 }

[[checks]]
id = "x3 of a"
run = "a"
quantity = "final.x3"
thesis = 8.5
rtol = 0.005
source = "eq. (5.6)"
"""


def write(tmp_path, text, name="tiny.toml"):
    path = tmp_path / name
    path.write_text(textwrap.dedent(text), encoding="utf-8")
    return path


@pytest.fixture(scope="module")
def fig54_outcome(study_outcome) -> ScenarioOutcome:
    return study_outcome("fig5.4")


@pytest.fixture
def clean_registry():
    saved = dict(_scenario._REGISTERED)
    yield
    _scenario._REGISTERED.clear()
    _scenario._REGISTERED.update(saved)


# --- fig5.4 --------------------------------------------------------------------

def test_fig54_is_registered_and_loads():
    assert "fig5.4" in list_scenarios()
    sc = load_scenario("fig5.4")
    assert isinstance(sc, Scenario) and sc.name == "fig5.4"
    assert [r.label for r in sc.runs] == ["K=5, D=1", "K=1, D=1", "K=1, D=0.5"]
    assert [(r.controller.K, r.controller.D) for r in sc.runs] == [(5, 1), (1, 1), (1, 0.5)]
    for r in sc.runs:  # the thesis' PI regulator of sec. 5.5 for every run
        assert isinstance(r.controller, ImpedanceController)
        assert (r.controller.Kc, r.controller.Ti) == (0.02, 2.0)
        assert r.contact.k == 5.0 and r.surface == Constant(7.0) and r.reference == Constant(10.0)
    assert len(sc.checks) == 7 and sc.plot_until == 5.0
    assert [c.status for c in sc.checks] == ["reproduced"] * 6 + ["not-reproduced"]


def test_fig54_loads_by_path_too():
    sc = load_scenario(_scenario.scenario_directory() / "fig5.4.toml")
    assert sc.name == "fig5.4" and sc.path.name == "fig5.4.toml"


@pytest.mark.parametrize("label, x_inf, F_inf", [
    ("K=5, D=1", 8.5, 7.5),     # eqs. (5.5)-(5.6), sec. 5.5
    ("K=1, D=1", 7.5, 2.5),     # eqs. (5.5)-(5.6) with K = 1
    ("K=1, D=0.5", 7.5, 2.5),   # D changes the transient, not the equilibrium
])
def test_fig54_reaches_the_thesis_equilibrium(fig54_outcome, label, x_inf, F_inf):
    run = next(r for r in fig54_outcome.runs if r.label == label)
    final = run.result.final()
    assert abs(final["x3"] - x_inf) <= 0.005 * x_inf
    assert abs(final["force"] - F_inf) <= 0.01 * F_inf
    assert run.predicted == pytest.approx({"x_inf": x_inf, "F_inf": F_inf})


def test_fig54_checks_all_pass(fig54_outcome):
    *equilibria, peak = fig54_outcome.checks
    assert len(equilibria) == 6 and fig54_outcome.passed
    for c in equilibria:
        assert c.scenario == "fig5.4" and c.thesis in (8.5, 7.5, 2.5) and "(5." in c.source
        assert c.tolerance in ({"rtol": 0.005}, {"rtol": 0.01}) and c.outcome == "pass"
    # Fig 5.4's velocity axis (0-6 rad/s) is not reproduced with the assumed 0.6 Nm:
    # declared, counted apart, not a pass
    assert peak.outcome == "not reproduced" and peak.value > 6.0 and "torque limit" in peak.reason
    stems = [spec.stem for spec in fig54_outcome.figures]
    assert stems == ["fig5.4"]


def test_progress_is_called_once_per_run(tmp_path):
    calls = []
    load_scenario(write(tmp_path, BASE)).run(progress=calls.append)
    assert calls == [1, 1]


# --- merge semantics -----------------------------------------------------------

def test_run_controller_is_merged_over_the_base(tmp_path):
    sc = Scenario.from_file(write(tmp_path, BASE))
    a, b = sc.runs
    assert (a.controller.K, a.controller.D, a.controller.Kc, a.controller.Ti) == (5, 1, 0.02, 2.0)
    assert (b.controller.K, b.controller.D, b.controller.Kc) == (1, 0.5, 0.02)
    assert a.params["type"] == "impedance" and a.params["K"] == 5.0


def test_same_type_merges_and_run_values_win(tmp_path):
    text = BASE.replace('controller = { K = 1.0, D = 0.5 }',
                        'controller = { type = "impedance", K = 1.0, D = 0.5, Kc = 0.05 }')
    b = Scenario.from_file(write(tmp_path, text)).runs[1]
    assert (b.controller.Kc, b.controller.Ti) == (0.05, 2.0)


def test_another_type_replaces_the_base(tmp_path):
    text = BASE.replace(
        'controller = { K = 1.0, D = 0.5 }',
        'controller = { type = "direct-force", force_gain = 0.2, force_integral_time = 0.1, '
        'position_gain = 1.0, velocity_gain = 0.05 }\nreference = { value = 6.0 }')
    b = Scenario.from_file(write(tmp_path, text)).runs[1]
    assert isinstance(b.controller, DirectForceController) and b.controller_type == "direct-force"
    assert b.reference == Constant(6.0)  # the run's reference replaces the scenario's
    assert b.predicted() is None         # (5.5)-(5.6) describe impedance control only


def test_run_overrides_surface_contact_and_duration(tmp_path):
    text = BASE.replace(
        'controller = { K = 1.0, D = 0.5 }',
        'controller = { K = 1.0, D = 0.5 }\nduration = 0.1\ncontact = { k = 2.0 }\n'
        'surface = { type = "sinusoid", mean = 7.0, amplitude = 0.5, period = 10.0 }')
    a, b = Scenario.from_file(write(tmp_path, text)).runs
    assert (a.duration, a.contact.k, a.surface) == (0.2, 5.0, Constant(7.0))
    assert b.duration == 0.1 and b.contact.k == 2.0 and b.contact.lever_arm == 0.014
    assert b.surface == Sinusoid(mean=7.0, amplitude=0.5, period=10.0)
    assert b.predicted() is None  # moving surface: no single equilibrium


def test_signal_tables(tmp_path):
    steps = 'value = { type = "steps", initial = 9.0, times = [0.1], values = [10.0] }'
    text = BASE.replace("value = 10.0", steps)
    sc = Scenario.from_file(write(tmp_path, text))
    assert sc.runs[0].reference == Steps(initial=9.0, times=(0.1,), values=(10.0,))
    table = 'position = { type = "table", times = [0, 1], values = [7, 8] }'
    text = BASE.replace("position = 7.0", table)
    xc = Scenario.from_file(write(tmp_path, text)).runs[0].surface
    assert xc.value(np.array([0.5])) == pytest.approx([7.5])


def test_scenario_without_runs_has_one_run_of_the_base(tmp_path):
    text = BASE.split("[[runs]]")[0].replace('Ti = 2.0', 'Ti = 2.0\nK = 5.0\nD = 1.0')
    sc = Scenario.from_file(write(tmp_path, text))
    assert [r.label for r in sc.runs] == ["tiny"] and sc.runs[0].controller.K == 5.0


# --- bad input --------------------------------------------------------------------

BAD = [
    # (replace this, with this, words the message must contain)
    ('K = 5.0, D = 1.0', 'K = 5.0, D = 1.0, Kx = 3', ["runs[0].controller.Kx", "3"]),
    ('K = 1.0, D = 0.5', 'K = -1.0, D = 0.5', ["runs[1].controller.K", "-1.0", ">= 0"]),
    ('K = 1.0, D = 0.5', 'K = "five", D = 0.5', ["runs[1].controller.K", "'five'", "real number"]),
    ('Kc = 0.02', 'Kc = -0.02', ["controller.Kc", "-0.02", "> 0"]),
    ('k = 5.0', 'k = -5.0', ["contact.k", "-5.0", "> 0"]),
    ('k = 5.0', 'k = nan', ["contact.k", "nan", "finite"]),
    ('[model]', '[modle]\nx = 1\n[model]', ["unknown key modle"]),
    ('preset = "irb2000_joint1"', 'preset = "irb2000"', ["model.preset", "'irb2000'", "irb2000_joint1"]),
    ('preset = "irb2000_joint1"', 'preset = "irb2000_joint1"\nfile = "m.toml"', ["model", "either preset or file"]),
    ('type = "impedance"', 'type = "admittance"', ["controller.type", "'admittance'", "direct-force"]),
    ('duration = 0.2', 'duration = "long"', ["scenario.duration", "'long'", "a number"]),
    ('duration = 0.2', 'duration = -1.0', ["scenario.duration", "-1.0", "> 0"]),
    ('run = "a"', 'run = "c"', ["checks[0].run", "'c'", "'a'", "'b'"]),
    ('quantity = "final.x3"', 'quantity = "final.x9"', ["checks[0].quantity", "final.x9", "final.x3"]),
    ('rtol = 0.005', '', ["checks[0].rtol", "missing"]),
    ('rtol = 0.005', 'rtol = 0.005\nbound = 1.0', ["checks[0].bound", "either"]),
    ('rtol = 0.005', 'rtol = -0.005', ["checks[0].rtol", "-0.005", ">= 0"]),
    ('quantity = "final.x3"', 'quantity = "max_force_error_after"', ["checks[0].quantity", "force"]),
    ('label = "b"', 'label = "a"', ["runs[1].label", "'a'"]),
    ('position = 7.0', 'position = { type = "wave" }', ["surface.position.type", "'wave'", "sinusoid"]),
    ('position = 7.0', 'position = { type = "sinusoid", mean = 7.0, amplitude = 1.0, period = -2.0 }',
     ["surface.position.period", "-2.0", "> 0"]),
    ('position = 7.0', 'position = { type = "sinusoid", mean = 7.0, amplitude = 1.0 }',
     ["surface.position.period", "missing"]),
    ('value = 10.0', 'value = [10.0]', ["reference.value", "[10.0]"]),
    ('title = "A tiny scenario"', '', ["scenario.title", "missing"]),
]


@pytest.mark.parametrize("old, new, words", BAD, ids=[w[0] for _, _, w in BAD])
def test_bad_input_names_key_path_and_value(tmp_path, old, new, words):
    assert old in BASE
    path = write(tmp_path, BASE.replace(old, new, 1))
    with pytest.raises(ScenarioError) as info:
        Scenario.from_file(path)
    message = str(info.value)
    assert str(path) in message
    for word in words:
        assert word in message, message


def test_windowed_metric_needs_after(tmp_path):
    text = BASE.replace('quantity = "final.x3"\nthesis = 8.5\nrtol = 0.005',
                        'quantity = "max_quasi_static_force_error_after"\nbound = 0.05')
    with pytest.raises(ScenarioError, match=r"checks\[0\]\.after is missing"):
        Scenario.from_file(write(tmp_path, text))
    with pytest.raises(ScenarioError, match=r"checks\[0\]\.after = 5\.0"):
        Scenario.from_file(write(tmp_path, text.replace("bound = 0.05", "bound = 0.05\nafter = 5.0")))
    ok = Scenario.from_file(write(tmp_path, text.replace("bound", "after = 0.1\nbound")))
    assert ok.checks[0].after == 0.1


def test_malformed_toml_gives_line_and_column(tmp_path):
    path = write(tmp_path, BASE.replace("k = 5.0", "k = = 5.0"))
    line = BASE.splitlines().index("k = 5.0") + 1
    with pytest.raises(ScenarioError, match=rf"malformed TOML.*line {line}, column \d+") as info:
        Scenario.from_file(path)
    assert str(path) in str(info.value)


def test_unknown_name_lists_the_known_ones():
    with pytest.raises(ScenarioError, match="nosuch") as info:
        load_scenario("nosuch")
    assert "fig5.4" in str(info.value)
    assert isinstance(info.value, ValueError) and isinstance(info.value, ForcekitError)


def test_missing_file(tmp_path):
    with pytest.raises(ScenarioError, match="no such scenario file"):
        load_scenario(tmp_path / "absent.toml")


# --- metrics and tolerances ----------------------------------------------------------

def synthetic_result(force, reference, surface, t=None):
    t = np.arange(len(force), dtype=float) if t is None else t
    n = len(t)
    return SimulationResult(t=t, x=np.zeros((n, 4)), u=np.zeros(n), force=np.asarray(force, float),
                            position_measured=np.zeros(n), force_measured=np.asarray(force, float),
                            reference=np.broadcast_to(reference, n), surface=np.broadcast_to(surface, n),
                            events=np.zeros((0, 2)), Ts=1.0)


def test_max_force_error_after():
    run = _scenario.RunSpec("r", "direct-force", DirectForceController(0.2, 0.1, 1.0, 0.05),
                            Constant(4.0), Constant(7.0), None, 4.0)
    result = synthetic_result([0.0, 9.0, 4.4, 3.8, 4.0], 4.0, 7.0)
    assert METRICS["max_force_error_after"].compute(run, result, 2.0) == pytest.approx(0.1)
    assert METRICS["max_force_error_after"].compute(run, result, 0.0) == pytest.approx(1.25)


def test_max_quasi_static_force_error_after():
    # eqs. (5.5)-(5.6): K = k = 5, xr = 10, xc(t) = 7, 8, 9 -> F_qs = 7.5, 5.0, 2.5
    run = _scenario.RunSpec("r", "impedance", ImpedanceController(K=5.0, D=1.0),
                            Constant(10.0), Table(times=(0.0, 2.0), values=(7.0, 9.0)),
                            ContactSpring(k=5.0), 2.0)
    result = synthetic_result([7.5, 5.5, 2.0], 10.0, [7.0, 8.0, 9.0])
    value = METRICS["max_quasi_static_force_error_after"].compute(run, result, 1.0)
    assert value == pytest.approx(max(0.5 / 5.0, 0.5 / 2.5))


def test_check_tolerances():
    def check(thesis, **tol):
        return CheckSpec("c", "r", "final.x3", thesis, tol, None, "")
    assert check(10.0, rtol=0.01).passes(10.09) and not check(10.0, rtol=0.01).passes(10.11)
    assert check(10.0, atol=0.5).passes(9.6) and not check(10.0, atol=0.5).passes(9.4)
    assert check(None, bound=0.05).passes(0.05) and not check(None, bound=0.05).passes(0.051)
    assert not check(10.0, rtol=1.0).passes(math.nan)


# --- registry ------------------------------------------------------------------------

class _Dummy:
    name, title, source = "dummy", "A Python-defined scenario", "test"

    def run(self, progress=None):
        return ScenarioOutcome(self.name, self.title, self.source, (), ())


def test_register_a_python_scenario(clean_registry):
    register_scenario("dummy", _Dummy)
    assert "dummy" in list_scenarios()
    assert isinstance(load_scenario("dummy"), _Dummy)
    with pytest.raises(ScenarioError, match="already registered"):
        register_scenario("dummy", _Dummy)
    with pytest.raises(ScenarioError, match="fig5.4"):
        register_scenario("fig5.4", _Dummy)


def test_factory_must_return_a_scenario(clean_registry):
    register_scenario("broken", lambda: 42)
    with pytest.raises(ScenarioError, match="broken"):
        load_scenario("broken")



def test_model_file_from_identify_is_accepted(tmp_path):
    # a model file as `forcekit identify --out` writes it drives a scenario
    from forcekit.models import TwoMassJoint, irb2000_joint1, save_model

    consistent = TwoMassJoint.from_transfer_parameters(irb2000_joint1().transfer_parameters())
    save_model(consistent, tmp_path / "joint.toml")
    text = load_scenario("fig5.4").path.read_text()
    assert 'preset = "irb2000_joint1"' in text
    path = tmp_path / "own.toml"
    path.write_text(text.replace('preset = "irb2000_joint1"', 'file = "joint.toml"', 1))
    scenario = Scenario.from_file(path)
    np.testing.assert_allclose(scenario.model.theta, consistent.theta)
    path.write_text(text.replace('preset = "irb2000_joint1"', 'file = "missing.toml"', 1))
    with pytest.raises(ScenarioError, match="missing.toml"):
        Scenario.from_file(path)


# --- check classes, user files without a citation, safe names --------------------

CHECK = """
[[checks]]
id = "x3 of b"
run = "b"
quantity = "final.x3"
bound = 100.0
source = "test"
"""


def test_a_check_declares_its_class_with_the_text_it_needs(tmp_path):
    sc = load_scenario(write(tmp_path, BASE + CHECK + 'status = "assumption"\nassumption = """a  stated\n guess"""\n'))
    assert [c.status for c in sc.checks] == ["reproduced", "assumption"]
    assert sc.checks[1].assumption == "a stated guess" and sc.checks[1].unit == "rad"
    sc = load_scenario(write(tmp_path, BASE + CHECK + 'status = "not-reproduced"\nreason = "why"\n'))
    assert (sc.checks[1].status, sc.checks[1].reason) == ("not-reproduced", "why")
    for extra, match in [('status = "assumption"\n', r"checks\[1\]\.assumption is missing"),
                         ('status = "not-reproduced"\n', r"checks\[1\]\.reason is missing"),
                         ('status = "consistency"\nassumption = "x"\n', r"checks\[1\]\.assumption"),
                         ('reason = "x"\n', r"checks\[1\]\.reason = 'x': expected nothing"),
                         ('status = "fine"\n', r"checks\[1\]\.status = 'fine'.*not-reproduced")]:
        with pytest.raises(ScenarioError, match=match):
            load_scenario(write(tmp_path, BASE + CHECK + extra))


def test_minimum_is_a_lower_bound(tmp_path):
    sc = load_scenario(write(tmp_path, BASE + CHECK.replace("bound = 100.0", "minimum = 1.0")))
    spec = sc.checks[1]
    assert spec.tolerance == {"min": 1.0} and spec.passes(1.0) and not spec.passes(0.99)
    assert not spec.passes(math.nan)
    with pytest.raises(ScenarioError, match=r"checks\[1\]\.minimum = 2.0: expected at most bound"):
        load_scenario(write(tmp_path, BASE + CHECK.replace("bound = 100.0", "bound = 1.0\nminimum = 2.0")))


def _result(status="reproduced", passed=True, **kw):
    from forcekit.studies import CheckResult

    return CheckResult("c", "s", "q", 1.0, None, {"bound": 2.0}, passed, "", status=status, **kw)


def test_a_declared_not_reproduced_check_is_neither_pass_nor_failure():
    missing = _result("not-reproduced", passed=False, reason="the model differs")
    assert missing.outcome == "not reproduced" and not missing.failed
    assert ScenarioOutcome("s", "t", "", (), (missing,)).passed
    # one that meets its tolerance is out of date: a failure, so the declaration gets fixed
    stale = _result("not-reproduced", passed=True, reason="the model differs")
    assert stale.outcome == "fail" and not ScenarioOutcome("s", "t", "", (), (stale,)).passed
    assert _result(passed=False).outcome == "fail"
    with pytest.raises(ScenarioError, match="needs a reason"):
        _result("not-reproduced", passed=False)
    with pytest.raises(ScenarioError, match="assumption"):
        _result("assumption")


def test_a_users_scenario_needs_no_citation(tmp_path):
    sc = load_scenario(write(tmp_path, BASE.replace('source = "test"\n', "", 1)))
    assert sc.source == ""


def test_a_built_in_scenario_keeps_its_citation(tmp_path, monkeypatch):
    monkeypatch.setattr(_scenario, "scenario_directory", lambda: tmp_path)
    with pytest.raises(ScenarioError, match=r"scenario\.source is missing"):
        load_scenario(write(tmp_path, BASE.replace('source = "test"\n', "", 1)))


def test_every_built_in_check_declares_its_class():
    import tomllib

    for path in sorted(_scenario.scenario_directory().glob("*.toml")):
        data = tomllib.loads(path.read_text())
        assert data["scenario"].get("source"), path.name
        for chk in data.get("checks", []):
            assert chk.get("status") in ("reproduced", "assumption", "consistency", "not-reproduced"), (
                path.name, chk["id"])


@pytest.mark.parametrize("name", ["../escaped", "/tmp/abs", ".hidden", "a/b", "a\\\\b", "x y"])
def test_a_scenario_name_must_be_a_safe_file_name(tmp_path, name):
    with pytest.raises(ScenarioError, match=r"scenario\.name = .*letters, digits and \. _ \+ -"):
        load_scenario(write(tmp_path, BASE.replace('name = "tiny"', f'name = "{name}"')))


def test_a_name_taken_from_the_file_name_is_checked_too(tmp_path):
    with pytest.raises(ScenarioError, match=r"scenario\.name \(from the file name\) = 'my case'"):
        load_scenario(write(tmp_path, BASE.replace('name = "tiny"\n', ""), name="my case.toml"))


@pytest.mark.parametrize("label", ["../up", "a/b", "a\\\\b", "..", "tab\\there"])
def test_a_run_label_has_no_path_separator(tmp_path, label):
    with pytest.raises(ScenarioError, match=r"runs\[0\]\.label = .*without / or"):
        load_scenario(write(tmp_path, BASE.replace('label = "a"', f'label = "{label}"')
                            .replace('run = "a"', f'run = "{label}"')))


def test_a_registered_name_is_checked(clean_registry):
    with pytest.raises(ScenarioError, match=r"name = '\.\./x'"):
        register_scenario("../x", lambda: None)


def test_metrics_carry_units():
    assert (METRICS["final.x3"].unit, METRICS["final.force"].unit, METRICS["design.c"].unit) == (
        "rad", "N", "Nm/N")
    assert METRICS["step_overshoot"].unit == "fraction" and METRICS["peak_velocity"].unit == "rad/s"
