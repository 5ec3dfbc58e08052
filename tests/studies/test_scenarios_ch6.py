"""Chapter-6 scenarios: observer-based controllers in scenario files, their metrics and checks.

Published numbers: Henriksson 2000, sec. 6.3 -- Fig 6.3 (K = 15, k = 5, xc = -3,
xr = 0) has the nominal x_inf = -0.75 rad, F_inf = 11.25 N of eqs. (5.5)-(5.6);
for K = 40, D = 1, R = 1000 the force scaling is c = 0.005.
"""

from __future__ import annotations

import math
import textwrap

import numpy as np
import pytest

from forcekit import ScenarioError
from forcekit.analysis import observer_loop_equilibrium
from forcekit.control import (ObserverComplianceController, ObserverDirectForceController,
                             ObserverImpedanceController, butterworth_observer, lqr_design)
from forcekit.models import ContactSpring, irb2000_joint1
from forcekit.signals import Constant, Steps
from forcekit.simulation import SimulationResult
from forcekit.studies import METRICS, RunSpec, Scenario, load_scenario
from forcekit.studies._metrics import reference_intervals

CH6 = ("fig6.3", "fig6.4", "fig6.6", "fig6.7", "fig6.9")

BASE = """
[scenario]
name = "obs"
title = "An observer-based scenario"
source = "test"
duration = 0.5
x0 = [-1.0, 0.0, -1.0, 0.0]

[model]
preset = "irb2000_joint1"

[contact]
k = 5.0
lever_arm = 0.006

[surface]
position = -0.5

[reference]
value = 0.0

[controller]
type = "observer-impedance"
K = 15.0
D = 1.0
observer = "butterworth:110"
torque_limit = 0.6

[[runs]]
label = "a"

[[runs]]
label = "b"
controller = { K = 40.0, observer = { type = "kalman", process_noise = 1.0, measurement_noise = 1e-8 } }

[[checks]]
id = "x3 of a"
run = "a"
quantity = "final.x3_vs_predicted"
bound = 1e-3
source = "test"
"""


def write(tmp_path, text, name="obs.toml"):
    path = tmp_path / name
    path.write_text(textwrap.dedent(text), encoding="utf-8")
    return path


@pytest.fixture(scope="module")
def outcomes(study_outcome):
    return {name: study_outcome(name) for name in CH6}


@pytest.fixture(scope="module")
def model():
    return irb2000_joint1()


# --- the scenarios ------------------------------------------------------------------

@pytest.mark.parametrize("name", CH6)
def test_scenario_loads_and_its_checks_pass(outcomes, name):
    outcome = outcomes[name]
    assert outcome.checks, name
    failed = [(c.id, c.value) for c in outcome.checks if c.outcome == "fail"]
    assert not failed, failed
    for c in outcome.checks:
        assert math.isfinite(c.value) and c.source
        assert c.thesis is not None or "bound" in c.tolerance or "min" in c.tolerance
        # a declared not-reproduced check fails its comparison and says why
        assert c.passed == (c.status != "not-reproduced") and (c.reason or c.status != "not-reproduced")
    assert [spec.stem for spec in outcome.figures] == [name]


def test_fig63_ends_at_the_closed_loop_point_not_the_nominal(outcomes):
    run = outcomes["fig6.3"].runs[0]
    p, final = run.predicted, run.result.final()
    assert final["x3"] == pytest.approx(p["x_inf"], rel=1e-6)
    assert final["force"] == pytest.approx(p["F_inf"], rel=1e-6)
    # sec. 6.3: nominal values of (5.5)-(5.6), which the closed loop does not reach
    assert p["nominal"]["x_inf"] == pytest.approx(-0.75)
    assert p["nominal"]["F_inf"] == pytest.approx(11.25)
    assert "lever_arm" in p["nominal"]["differs_because"]
    assert p["x_inf"] < -0.75 and p["F_inf"] < 11.25  # the servo yields to the force on the arm
    assert run.params["type"] == "observer-impedance" and run.params["K"] == 15.0
    assert run.params["observer"] == {"type": "butterworth", "radius": 110.0, "order": 4, "lever_arm": 0.0}


def test_fig64_force_scaling_is_the_thesis_value(outcomes):
    check = next(c for c in outcomes["fig6.4"].checks if c.quantity == "design.c")
    assert check.value == pytest.approx(0.005, rel=1e-3) and check.thesis == 0.005  # sec. 6.3


def test_fig66_lower_K_yields_more(outcomes):
    runs = {r.label: r.result for r in outcomes["fig6.6"].runs}
    i = np.searchsorted(runs["K=30"].t, 10.99)
    assert runs["K=30"].x[i, 2] < runs["K=40"].x[i, 2] < -1.0
    pushed = [lv for lv in outcomes["fig6.6"].runs[0].predicted["levels"] if lv["external_force"] == 50.0]
    assert pushed and pushed[0]["x_inf"] == pytest.approx(runs["K=30"].x[i, 2], rel=1e-6)


def test_fig69_saturates_and_still_settles(outcomes):
    outcome = outcomes["fig6.9"]
    by_quantity = {}
    for c in outcome.checks:
        by_quantity.setdefault(c.quantity, []).append(c)
    assert by_quantity["torque_headroom"][0].value <= 0.0
    assert by_quantity["position_limit_headroom"][0].value <= 0.0
    assert {c.step for c in by_quantity["step_overshoot"]} == {None, 0, 3, 4}
    result = outcome.runs[0].result
    assert len(reference_intervals(result)) == 5
    assert np.nanmax(np.abs(result.u)) == pytest.approx(0.6)
    assert outcome.runs[0].predicted["r_inf"] == pytest.approx(
        outcome.runs[0].predicted["levels"][0]["r_inf"])


def test_figures_draw_the_new_panels(outcomes):
    from forcekit.report import plot_runs

    fig = plot_runs(outcomes["fig6.3"], panels=("velocity_estimate", "control"))
    assert [a.get_ylabel() for a in fig.axes] == ["Velocity (rad/sec)", "Control signal (Nm)"]
    assert "observer estimate" in [line.get_label() for line in fig.axes[0].get_lines()]
    fig = plot_runs(outcomes["fig6.9"], panels=("position_reference",))
    r = fig.axes[0].get_lines()[0].get_ydata()
    p = outcomes["fig6.9"].runs[0].predicted
    assert np.nanmax(r) == pytest.approx(27.0)                  # the upper position limit
    assert r[-3] == pytest.approx(p["r_inf"], rel=1e-6)          # r at rest at the end


# --- parsing observer-based controllers -----------------------------------------------

def test_observer_controllers_are_designed_from_the_keys(tmp_path, model):
    sc = Scenario.from_file(write(tmp_path, BASE))
    a, b = sc.runs
    assert isinstance(a.controller, ObserverImpedanceController)
    assert a.controller.feedback.K == 15.0 and a.controller.feedback.R == 1000.0  # R default
    assert a.controller.observer.method == "butterworth" and a.controller.Ts == 0.005
    ref = butterworth_observer(model, 110.0)
    assert np.allclose(a.controller.observer.Ko, ref.Ko)
    assert a.controller.torque_limit == 0.6
    # run b: K merged over the base, the observer table replaces the base's string
    assert b.controller.feedback.K == 40.0 and b.controller.torque_limit == 0.6
    assert b.controller.observer.method == "kalman"
    assert b.params["observer"] == {"type": "kalman", "process_noise": 1.0, "measurement_noise": 1e-8,
                                    "lever_arm": 0.0}
    assert set(b.params) >= {"K", "D", "R", "q3", "q4", "Ts", "L", "c", "torque_limit"}
    assert "feedback" not in b.params


def test_observer_runs_end_at_their_stationary_point(tmp_path):
    outcome = Scenario.from_file(write(tmp_path, BASE.replace("duration = 0.5", "duration = 6.0"))).run()
    for run in outcome.runs:
        assert run.result.final()["x3"] == pytest.approx(run.predicted["x_inf"], rel=1e-5)
    assert outcome.passed


@pytest.mark.parametrize("kind, cls", [("observer-compliance", ObserverComplianceController),
                                       ("observer-direct-force", ObserverDirectForceController)])
def test_the_other_observer_laws(tmp_path, kind, cls):
    text = BASE.replace('type = "observer-impedance"', f'type = "{kind}"').split("[[runs]]")[0]
    if kind == "observer-direct-force":
        text = text.replace("value = 0.0", "value = 2.0").replace(
            "torque_limit = 0.6", "torque_limit = 0.6\nforce_gain = 0.5\nposition_limits = [-5.0, 5.0]")
    sc = Scenario.from_file(write(tmp_path, text))
    ctrl = sc.runs[0].controller
    assert isinstance(ctrl, cls) and ctrl.feedback.K == 15.0
    if kind == "observer-direct-force":
        assert ctrl.force_gain == 0.5 and ctrl.position_limits == (-5.0, 5.0)
        assert sc.runs[0].params["lr"] == pytest.approx(ctrl.feedback.lr)
        assert sc.runs[0].predicted()["F_inf"] == pytest.approx(2.0)


def test_observer_table_forms(tmp_path):
    for form, radius in (('"butterworth"', 110.0), ('{ type = "butterworth", radius = 80 }', 80.0),
                         ('"butterworth:95.5"', 95.5)):
        sc = Scenario.from_file(write(tmp_path, BASE.replace('"butterworth:110"', form)))
        assert sc.runs[0].design["observer"]["radius"] == radius
        assert np.abs(sc.runs[0].controller.observer.poles) == pytest.approx(np.full(4, radius))


def test_external_force_forms(tmp_path):
    push = '{ type = "steps", initial = 0.0, times = [0.1], values = [50.0] }'
    top = BASE.replace("[controller]", f"[external_force]\nvalue = {push}\n\n[controller]")
    a, b = Scenario.from_file(write(tmp_path, top)).runs
    assert a.external_force == Steps(0.0, (0.1,), (50.0,)) == b.external_force
    typed = BASE.replace("[controller]", "[external_force]\ntype = \"constant\"\nvalue = 5.0\n\n[controller]")
    assert Scenario.from_file(write(tmp_path, typed)).runs[0].external_force == Constant(5.0)
    own = BASE.replace('label = "b"', 'label = "b"\nexternal_force = 20.0')
    a, b = Scenario.from_file(write(tmp_path, own)).runs
    assert a.external_force == Constant(0.0) and b.external_force == Constant(20.0)


BAD = [
    # (replace this, with this, words the message must contain)
    ("K = 15.0", "K = 15.0\nKx = 3", ["controller.Kx", "3", "force_scaling"]),
    ("K = 15.0", "K = -15.0", ["controller.K", "-15.0", ">= 0"]),
    ("K = 15.0", "", ["controller.K", "missing"]),
    ("D = 1.0", "D = 1.0\nR = 0.0", ["controller.R", "0.0", "> 0"]),
    ("torque_limit = 0.6", "torque_limit = -0.6", ["controller.torque_limit", "-0.6", "> 0"]),
    ('"butterworth:110"', '"luenberger:3"', ["controller.observer", "luenberger", "butterworth"]),
    ('"butterworth:110"', '"butterworth:fast"', ["controller.observer", "fast"]),
    ('"butterworth:110"', '{ type = "butterworth", radius = -1.0 }', ["controller.observer.radius", "-1.0"]),
    ('"butterworth:110"', '{ type = "butterworth", order = 3 }', ["controller.observer.order", "3", "4"]),
    ('"butterworth:110"', '{ radius = 90.0 }', ["controller.observer.type", "missing"]),
    ('"butterworth:110"', '{ type = "butterworth", poles = 2 }', ["controller.observer.poles"]),
    (", measurement_noise = 1e-8", "", ["runs[1].controller.observer.measurement_noise", "missing"]),
    ("K = 40.0,", "K = 40.0, switch_time = true,", ["runs[1].controller.switch_time", "True"]),
    ('type = "observer-impedance"', 'type = "observer-admittance"', ["controller.type", "observer-direct-force"]),
    ("position = -0.5", 'position = { type = "sinusoid", mean = -0.5, amplitude = 0.1, period = 1.0 }',
     ["checks[0].quantity", "final.x3_vs_predicted", "predicted stationary point"]),
    ('label = "b"', 'label = "b"\nexternal_force = { type = "ramp" }', ["runs[1].external_force.type", "'ramp'"]),
    ('quantity = "final.x3_vs_predicted"\nbound = 1e-3',
     'quantity = "x3_at"\nbound = 1e-3', ["checks[0].at", "missing"]),
    ('quantity = "final.x3_vs_predicted"\nbound = 1e-3',
     'quantity = "x3_at"\nat = 0.6\nbound = 1e-3', ["checks[0].at", "0.6", "within"]),
    ('quantity = "final.x3_vs_predicted"\nbound = 1e-3',
     'quantity = "final.x3_vs_predicted"\nat = 0.2\nbound = 1e-3', ["checks[0].at", "takes no time"]),
    ('quantity = "final.x3_vs_predicted"\nbound = 1e-3',
     'quantity = "deflection_ratio_at"\nat = 0.2\nbound = 1.0', ["checks[0].other", "missing"]),
    ('quantity = "final.x3_vs_predicted"\nbound = 1e-3',
     'quantity = "deflection_ratio_at"\nat = 0.2\nother = "a"\nbound = 1.0', ["checks[0].other", "'a'", "'b'"]),
    ('quantity = "final.x3_vs_predicted"\nbound = 1e-3',
     'quantity = "step_overshoot"\nbound = 0.2', ["checks[0].quantity", "force"]),
    ('quantity = "final.x3_vs_predicted"\nbound = 1e-3',
     'quantity = "torque_headroom"\nstep = 1\nbound = 0.0', ["checks[0].step", "takes no step"]),
    ('quantity = "final.x3_vs_predicted"\nbound = 1e-3',
     'quantity = "position_limit_headroom"\nbound = 0.0', ["checks[0].quantity", "position_limits"]),
]


@pytest.mark.parametrize("old, new, words", BAD, ids=[w[0] for _, _, w in BAD])
def test_bad_observer_input_names_key_path(tmp_path, old, new, words):
    assert old in BASE
    path = write(tmp_path, BASE.replace(old, new, 1))
    with pytest.raises(ScenarioError) as info:
        Scenario.from_file(path)
    message = str(info.value)
    assert str(path) in message
    for word in words:
        assert word in message, message


def test_external_force_needs_a_contact(tmp_path):
    text = BASE.replace("[contact]\nk = 5.0\nlever_arm = 0.006\n", "").split("[[checks]]")[0]
    text = text.replace('label = "b"', 'label = "b"\nexternal_force = 50.0')
    with pytest.raises(ScenarioError, match=r"runs\[1\]\.external_force: an external force needs a \[contact\]"):
        Scenario.from_file(write(tmp_path, text))


def test_step_index_is_checked_against_the_reference(tmp_path):
    text = BASE.replace('type = "observer-impedance"', 'type = "observer-direct-force"').replace(
        "value = 0.0", 'value = { type = "steps", initial = 2.0, times = [0.2, 9.0], values = [3.0, 4.0] }')
    text = text.replace('quantity = "final.x3_vs_predicted"\nbound = 1e-3',
                        'quantity = "step_overshoot"\nstep = 2\nbound = 0.2')
    with pytest.raises(ScenarioError, match=r"checks\[0\]\.step = 2: expected .* 0 to 1"):
        Scenario.from_file(write(tmp_path, text))
    assert Scenario.from_file(write(tmp_path, text.replace("step = 2", "step = 1"))).checks[0].step == 1


# --- metrics on synthetic results ------------------------------------------------------

def synthetic(t, *, x3=None, force=None, u=None, reference=0.0):
    t = np.asarray(t, float)
    n = t.size
    x = np.zeros((n, 4))
    if x3 is not None:
        x[:, 2] = x3
    force = np.zeros(n) if force is None else np.asarray(force, float)
    return SimulationResult(t=t, x=x, u=np.zeros(n) if u is None else np.asarray(u, float), force=force,
                            position_measured=x[:, 0], force_measured=force,
                            reference=np.broadcast_to(reference, n), surface=np.full(n, math.inf),
                            events=np.zeros((0, 2)), Ts=float(t[1] - t[0]))


def observer_run(model, controller, *, reference=Constant(0.0), external_force=Constant(0.0),
                 contact=ContactSpring(lever_arm=0.006), surface=Constant(math.inf), label="r"):
    kind = {ObserverImpedanceController: "observer-impedance",
            ObserverComplianceController: "observer-compliance",
            ObserverDirectForceController: "observer-direct-force"}[type(controller)]
    return RunSpec(label, kind, controller, reference, surface, contact, 4.0,
                   external_force=external_force, design={}, model=model)


def test_values_at_a_time():
    result = synthetic([0.0, 1.0, 2.0, 3.0], x3=[0.0, -1.0, -2.0, -3.0], force=[0, 5, 6, 7],
                       u=[0.1, 0.2, 0.3, np.nan])
    run = None
    assert METRICS["x3_at"].evaluate(run, result, at=2.0) == -2.0
    assert METRICS["x3_at"].evaluate(run, result, at=2.5) == -2.0   # the last sample at or before
    assert METRICS["force_at"].evaluate(run, result, at=1.0 - 1e-12) == 5.0  # rounding of the grid
    assert METRICS["u_at"].evaluate(run, result, at=3.0) == 0.3     # the last command held
    assert METRICS["return_error"].evaluate(run, result) == 3.0


def test_step_metrics_known_answers():
    # reference 3 -> 6 -> 4: the first interval steps from the start force 0
    t = np.arange(9.0)
    ref = np.array([3, 3, 3, 6, 6, 6, 4, 4, 4], float)
    force = np.array([0, 3.3, 3.03, 3.0, 6.9, 6.0, 4.0, 3.5, 3.96])
    result = synthetic(t, force=force, reference=ref)
    intervals = reference_intervals(result)
    assert [(lv, prev) for _, lv, prev in intervals] == [(3, 0), (6, 3), (4, 6)]
    assert [list(i) for i, _, _ in intervals] == [[0, 1, 2], [3, 4, 5], [6, 7, 8]]
    over = METRICS["step_overshoot"]
    assert over.evaluate(None, result, step=0) == pytest.approx(0.3 / 3)
    assert over.evaluate(None, result, step=1) == pytest.approx(0.9 / 3)
    assert over.evaluate(None, result, step=2) == pytest.approx(0.5 / 2)   # 4 - 3.5 below, per step 2
    assert over.evaluate(None, result) == pytest.approx(0.3)
    settle = METRICS["step_settling_error"]
    assert settle.evaluate(None, result, step=0) == pytest.approx(0.01)
    assert settle.evaluate(None, result, step=2) == pytest.approx(0.01)
    assert settle.evaluate(None, result) == pytest.approx(0.01)
    assert math.isnan(settle.evaluate(None, result, step=7))


def test_torque_headroom():
    class Run:
        controller = type("C", (), {"torque_limit": 0.6})()
    result = synthetic([0.0, 1.0, 2.0], u=[0.2, -0.6, np.nan])
    assert METRICS["torque_headroom"].evaluate(Run(), result) == 0.0
    result = synthetic([0.0, 1.0, 2.0], u=[0.2, -0.5, np.nan])
    assert METRICS["torque_headroom"].evaluate(Run(), result) == pytest.approx(0.1)


def test_deflection_metrics_against_the_static_gain(model):
    ob = butterworth_observer(model, 110.0)
    push = Steps(0.0, (1.0,), (50.0,))
    runs = {}
    for K in (40.0, 30.0):
        ctrl = ObserverImpedanceController(lqr_design(model, K=K, D=1.0), ob)
        eq = observer_loop_equilibrium(model, ctrl, reference=0.0, lever_arm=0.006, external_force=50.0)
        runs[K] = (observer_run(model, ctrl, external_force=push, label=f"K={K:g}"), eq.x[2])
    spec, x_static = runs[40.0]
    # a result that sits 2 % beyond the static deflection at t = 2 s
    result = synthetic([0.0, 1.0, 2.0, 3.0], x3=[0.0, 0.0, 1.02 * x_static, 0.0])
    assert METRICS["deflection_at"].evaluate(spec, result, at=2.0) == pytest.approx(1.02 * x_static)
    assert METRICS["deflection_error_at"].evaluate(spec, result, at=2.0) == pytest.approx(0.02)
    other_spec, x30 = runs[30.0]
    other = synthetic([0.0, 1.0, 2.0, 3.0], x3=[0.0, 0.0, x30, 0.0])
    ratio = METRICS["deflection_ratio_at"].evaluate(spec, result, at=2.0, other=(other_spec, other))
    assert ratio == pytest.approx(1.02 * x_static / x30) and ratio < 1.0


def test_predictions(model):
    ob = butterworth_observer(model, 110.0)
    fb = lqr_design(model, K=15.0, D=1.0)
    screen = ContactSpring(k=5.0, lever_arm=0.0)
    # no load on the arm: the closed loop reaches the nominal (5.5)-(5.6) point (sec. 6.3)
    run = observer_run(model, ObserverImpedanceController(fb, ob), contact=screen, surface=Constant(-3.0))
    p = run.predicted()
    assert p["x_inf"] == pytest.approx(-0.75) and p["F_inf"] == pytest.approx(11.25)
    assert p["nominal"]["x_inf"] == pytest.approx(-0.75)
    # out of reach of the surface: the free stationary point
    far = observer_run(model, ObserverImpedanceController(fb, ob), contact=screen, surface=Constant(3.0))
    assert far.predicted()["x_inf"] == pytest.approx(0.0, abs=1e-12) and far.predicted()["F_inf"] == 0.0
    # a moving surface has no single stationary point
    from forcekit.signals import Sinusoid
    moving = observer_run(model, ObserverComplianceController(fb, ob), contact=screen,
                          surface=Sinusoid(mean=-3.0, amplitude=1.0, period=5.0))
    assert moving.predicted() is None
    # direct force control with stepped references: one stationary point per interval
    df = ObserverDirectForceController(lqr_design(model, K=40.0, D=1.0), ob)
    steps = observer_run(model, df, reference=Steps(3.0, (2.0,), (6.0,)), contact=screen,
                         surface=Constant(1.0))
    levels = steps.predicted()["levels"]
    assert [lv["F_inf"] for lv in levels] == pytest.approx([3.0, 6.0])
    assert steps.predicted()["F_inf"] == pytest.approx(6.0)
    assert observer_run(model, df).predicted() is None   # no surface: no rest point


def test_predictions_respect_the_switch_and_the_torque_limit(model):
    ob = butterworth_observer(model, 110.0)
    fb = lqr_design(model, K=15.0, D=1.0)
    screen, wall = ContactSpring(k=5.0, lever_arm=0.006), Constant(-3.0)
    # the force term switched on after the run (4 s): compliance control throughout
    late = observer_run(model, ObserverImpedanceController(fb, ob, switch_time=10.0), contact=screen,
                        surface=wall)
    compliance = observer_run(model, ObserverComplianceController(fb, ob), contact=screen, surface=wall)
    assert late.predicted()["x_inf"] == pytest.approx(compliance.predicted()["x_inf"])
    assert "nominal" not in late.predicted()
    early = observer_run(model, ObserverImpedanceController(fb, ob, switch_time=1.0), contact=screen,
                         surface=wall)
    assert early.predicted()["nominal"]["x_inf"] == pytest.approx(-0.75)
    # holding 150 N on the arm takes 0.9 Nm, beyond a 0.6 Nm limit: no rest point
    strong = observer_run(model, ObserverComplianceController(fb, ob, torque_limit=0.6),
                          external_force=Constant(150.0))
    assert strong.predicted() is None
    assert observer_run(model, ObserverComplianceController(fb, ob),
                        external_force=Constant(150.0)).predicted()["F_inf"] == 150.0


def test_observer_lever_arm_key(tmp_path):
    # the measured force may be fed into the observer through the arm's lever
    text = load_scenario("fig6.3").path.read_text()
    marker = 'observer = "butterworth:110"'
    assert marker in text
    path = tmp_path / "g.toml"
    path.write_text(text.replace(marker, 'observer = { type = "butterworth", radius = 110.0, lever_arm = 0.006 }'))
    run = Scenario.from_file(path).runs[0]
    assert run.controller.observer.lever_arm == 0.006
    path.write_text(text.replace(marker, 'observer = { type = "butterworth", lever_arm = -1.0 }'))
    with pytest.raises(ScenarioError, match="lever_arm"):
        Scenario.from_file(path)
