"""The velocity-estimation study: observers vs filtered derivative (Figs 6.3 vs 5.5)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from forcekit import ParameterError
from forcekit.analysis import observer_loop_equilibrium
from forcekit.control import ImpedanceController
from forcekit.models import PositionSensor
from forcekit.studies._velocity_estimators import (VelocityStudyOutcome, filtered_derivative,
                                                  observer_estimates, observer_load_bias)
from forcekit.studies._velocity_study import NOMINAL_SENSOR, VelocityEstimationStudy
from forcekit.simulation import replay
from forcekit.studies import ScenarioOutcome, list_scenarios, load_scenario


@pytest.fixture(scope="module")
def study() -> VelocityEstimationStudy:
    return load_scenario("velocity-estimation")


@pytest.fixture(scope="module")
def outcome(study, study_outcome) -> VelocityStudyOutcome:
    return study_outcome(study.name)


def _run(outcome, label):
    return next(r for r in outcome.runs if r.label == label)


def _equilibrium(study, controller):
    return observer_loop_equilibrium(study.model, controller, reference=study.reference,
                                     lever_arm=study.lever_arm, k=study.contact_stiffness,
                                     xc=study.surface)


def test_registered_and_runs(study, outcome):
    assert "velocity-estimation" in list_scenarios()
    assert isinstance(study, VelocityEstimationStudy)
    assert isinstance(outcome, ScenarioOutcome) and outcome.name == "velocity-estimation"
    assert [r.label for r in outcome.runs][0] == "nominal"
    assert len(outcome.runs) == study.run_count
    labels = [r.label for r in outcome.runs]
    assert len(set(labels)) == len(labels)
    # the nominal run is closed by the forcekit observer's law, told the contact's lever
    nominal = outcome.runs[0]
    assert nominal.controller.observer.lever_arm == study.lever_arm == 0.006
    assert nominal.params["loop"] == "forcekit"
    # the zoh row reuses the nominal run: both rows' numbers are in its params
    assert {"nominal", "derivative step-invariant (zoh), nominal run"} <= set(
        nominal.params["velocity_rms_error"])


def test_rms_numbers_are_positive_and_consistent(outcome):
    est = outcome.estimates
    assert (est.t.shape == est.true.shape == est.observer.shape == est.thesis_observer.shape
            == est.derivative.shape)
    assert est.t.size == 1000  # 5 s at 5 ms
    assert est.derivative_method == "foh"
    assert est.rms_observer > 0 and est.rms_thesis_observer > 0 and est.rms_derivative > 0
    assert math.isfinite(est.ratio) and est.ratio == est.rms_derivative / est.rms_observer
    assert est.thesis_ratio == est.rms_derivative / est.rms_thesis_observer
    # the run is the contact transient of Fig 6.3: the arm passes the screen at xc = -3
    result = outcome.runs[0].result
    assert result.x[0, 2] == -12.0 and result.x[-1, 2] > -3.0 and result.force[-1] > 0
    assert np.max(np.abs(est.true)) > 10.0


def test_the_check_is_the_ratio_criterion(outcome):
    check, thesis_check = outcome.checks  # the thesis observer's: declared not reproduced
    assert thesis_check.status == "not-reproduced" and thesis_check.outcome == "not reproduced"
    assert thesis_check.value == pytest.approx(1 / outcome.estimates.thesis_ratio, rel=1e-12)
    assert check.status == "assumption" and "load" in check.assumption
    est = outcome.estimates
    assert check.value == pytest.approx(1 / est.ratio, rel=1e-12)
    assert check.thesis is None and check.tolerance == {"bound": pytest.approx(1 / 3)}
    assert check.passed == (est.ratio >= 3.0)
    assert check.scenario == "velocity-estimation" and check.run == "nominal"


def test_done_when_observer_error_is_three_times_smaller(outcome):
    # The criterion for Henriksson 2000, sec. 6.3: the observer's velocity of
    # Fig 6.3 "improved a lot" over the differentiated, filtered position of Fig 5.5.
    assert outcome.estimates.ratio >= 3.0
    assert outcome.checks[0].passed


def test_thesis_observer_is_worse_than_the_derivative_over_the_run(outcome):
    # informational: without the force input the contact bias dominates its error;
    # in the transient before contact settles it is still the better estimate
    assert outcome.thesis_ratio < 1.0
    (_, thesis_tr, deriv_tr), (_, thesis_c, deriv_c) = outcome.windows.values()
    assert thesis_tr < deriv_tr
    assert thesis_c > 10 * deriv_c


def test_deterministic_with_the_seed():
    a = VelocityEstimationStudy(sensitivity=False).run().estimates
    b = VelocityEstimationStudy(sensitivity=False).run().estimates
    np.testing.assert_array_equal(a.observer, b.observer)
    np.testing.assert_array_equal(a.thesis_observer, b.thesis_observer)
    np.testing.assert_array_equal(a.derivative, b.derivative)
    other = VelocityEstimationStudy(
        sensitivity=False, position_sensor=dataclasses.replace(NOMINAL_SENSOR, seed=1)).run().estimates
    assert not np.array_equal(a.derivative, other.derivative)


def test_figures_are_drawn(outcome):
    from matplotlib.figure import Figure

    from forcekit.report import draw_figure

    stems = [spec.stem for spec in outcome.figures]
    assert stems == ["velocity-estimation", "velocity-estimation-sensitivity"]
    for spec in outcome.figures:
        fig = draw_figure(spec)
        assert isinstance(fig, Figure) and fig.axes
    # the error panel's legend carries the three RMS values
    texts = [t.get_text() for t in draw_figure(outcome.figures[0]).axes[-1].get_legend().get_texts()]
    est = outcome.estimates
    for value in (est.rms_observer, est.rms_thesis_observer, est.rms_derivative):
        assert any(f"RMS {value:.3g} rad/s" in t for t in texts)


def test_filtered_derivative_is_the_kernels(outcome):
    # forcekit's chapter-5 velocity (kernel _derivative): an impedance law with
    # K = 0, D = 1, Kc = 1, F = 0 and xr = 0 commands u = d(xr - x1)/dt = -w, so
    # stepping it over the measured positions gives the kernel's velocity sample by sample
    result = outcome.runs[0].result
    q = result.position_measured[:-1]
    x0 = float(result.x[0, 0])
    law = ImpedanceController(K=0.0, D=1.0, Kc=1.0, Ts=result.Ts, derivative_time_constant=0.01)
    session = law.session(x0)
    u = np.array([session.step(np.array([0.0, qk, 0.0, 0.0, *[math.nan] * 4])) for qk in q])
    np.testing.assert_allclose(filtered_derivative(q, result.Ts, 0.01, initial=x0), -u,
                               rtol=0, atol=1e-12)
    np.testing.assert_allclose(outcome.estimates.derivative, -u, rtol=0, atol=1e-12)
    # the same through replay on the run (there the law also subtracts the measured force)
    _, u_replay = replay(law, result)
    np.testing.assert_allclose(outcome.estimates.derivative, -(u_replay + result.force_measured[:-1]),
                               rtol=0, atol=1e-11)
    # and the kernel's filter state: w = (q + xf)/Tf with xf the state of e = -q
    states, _ = replay(law, result)
    np.testing.assert_allclose(outcome.estimates.derivative, (q + states[:, 1]) / 0.01,
                               rtol=0, atol=1e-9)
    # the step-invariant form is a different filter
    assert not np.allclose(filtered_derivative(q, result.Ts, 0.01, initial=x0, method="zoh"), -u)


def test_filtered_derivative_ramp_gain():
    # analytic: the ramp-invariant filter (default) settles at v on a ramp; the
    # step-invariant one at v Ts / ((1 - a) Tf), 1.27 v at Ts = 5 ms, Tf = 10 ms
    Ts, Tf, v = 0.005, 0.01, 2.0
    q = v * Ts * np.arange(400)
    a = math.exp(-Ts / Tf)
    assert filtered_derivative(q, Ts, Tf)[-1] == pytest.approx(v, rel=1e-12)
    zoh = filtered_derivative(q, Ts, Tf, method="zoh")[-1]
    assert zoh == pytest.approx(v * Ts / ((1 - a) * Tf), rel=1e-12)
    assert zoh == pytest.approx(1.2707 * v, abs=1e-4 * v)
    for method in ("foh", "zoh"):
        assert filtered_derivative(np.full(5, 3.0), Ts, Tf, method=method).tolist() == [0.0] * 5
    with pytest.raises(ParameterError):
        filtered_derivative(q, Ts, Tf, method="tustin")


def test_observer_estimate_is_the_one_the_law_used(study, outcome):
    ctrl = study.controller()
    result = outcome.runs[0].result
    states, u = replay(ctrl, result)
    np.testing.assert_array_equal(u, result.u[:-1])
    np.testing.assert_array_equal(outcome.estimates.observer, states[:, 1])
    # the open-loop run of the same observer on the applied commands is the law's estimate
    np.testing.assert_allclose(observer_estimates(ctrl.observer, result), states[:, :4],
                               rtol=1e-13, atol=1e-12)
    # the thesis observer sees the same data
    np.testing.assert_array_equal(outcome.estimates.thesis_observer,
                                  observer_estimates(study.observer(0.0), result)[:, 1])
    with pytest.raises(ParameterError):
        observer_estimates(dataclasses.replace(ctrl.observer, Ts=0.001), result)


def test_replaying_a_second_law_feeds_it_its_own_command(study, outcome):
    # why the thesis observer is not taken from replay(thesis law, run): that law
    # computes a different command than the one applied, and its observer predicts with it
    result = outcome.runs[0].result
    states, u = replay(study.controller(0.0), result)
    assert np.max(np.abs(u - result.u[:-1])) > 1e-3
    assert not np.allclose(states[:, 1], outcome.estimates.thesis_observer)


def test_thesis_observer_bias_is_the_loop_fixed_point(study, outcome):
    # the fixed point of the implemented discrete observer, from the loop equilibrium
    # of the thesis' law, against the simulated errors in contact
    thesis_law = study.controller(0.0)
    eq = _equilibrium(study, thesis_law)
    assert eq.in_contact and eq.force > 0
    bias_eq = eq.xhat - eq.x
    assert bias_eq[1] > 0.1  # rad/s while the motor stands still
    # the same from the error equation alone (it is linear in the force)
    np.testing.assert_allclose(observer_load_bias(study.model, thesis_law.observer, eq.force,
                                                  study.lever_arm), bias_eq, rtol=1e-8, atol=1e-12)
    # in its own loop the thesis observer settles there
    run = _run(outcome, "loop closed by the thesis' observer law")
    t, x = run.result.t[:-1], run.result.x[:-1]
    states, u = replay(thesis_law, run.result)
    np.testing.assert_array_equal(u, run.result.u[:-1])
    settled = t >= 4.0
    assert np.mean(states[settled, 1] - x[settled, 1]) == pytest.approx(bias_eq[1], rel=0.005)
    assert run.result.force[-1] == pytest.approx(eq.force, rel=0.005)
    # on the nominal run (loop closed by the forcekit law) at its force
    est, result = outcome.estimates, outcome.runs[0].result
    scaled = bias_eq * float(result.force[-1]) / eq.force
    np.testing.assert_allclose(outcome.load_bias, scaled, rtol=1e-8, atol=1e-12)
    assert np.mean(est.thesis_observer_error[est.t >= 4.0]) == pytest.approx(scaled[1], rel=0.005)


def test_forcekit_observer_has_no_contact_bias(study, outcome):
    eq = _equilibrium(study, study.controller())
    np.testing.assert_allclose(eq.xhat, eq.x, rtol=0, atol=1e-9)
    assert np.allclose(observer_load_bias(study.model, study.observer(), eq.force, study.lever_arm),
                       0.0, atol=1e-12)
    est = outcome.estimates
    assert abs(np.mean(est.observer_error[est.t >= 4.0])) < 0.01
    # a wrong lever leaves the bias in proportion to the error
    thesis = observer_load_bias(study.model, study.observer(0.0), eq.force, study.lever_arm)
    low = observer_load_bias(study.model, study.observer(0.9 * study.lever_arm), eq.force,
                             study.lever_arm)
    np.testing.assert_allclose(low, 0.1 * thesis, rtol=1e-6, atol=1e-12)


def test_sensitivity_table(outcome):
    rows = {r["case"]: r for r in outcome.table()}
    assert list(rows)[0] == "nominal"
    assert rows["nominal"]["ratio"] == pytest.approx(outcome.ratio)
    assert rows["nominal"]["thesis_ratio"] == pytest.approx(outcome.thesis_ratio)
    for row in rows.values():
        assert row["rms_observer"] > 0 and row["rms_thesis_observer"] > 0
        assert row["rms_derivative"] > 0
    # the sensor sets the forcekit observer's error (the ripple most) ...
    assert rows["ideal sensor"]["rms_observer"] < 0.1 * rows["nominal"]["rms_observer"]
    assert rows["ripple a2 = 0"]["rms_observer"] < 0.5 * rows["nominal"]["rms_observer"]
    ripple2 = next(r for k, r in rows.items() if k.startswith("ripple 2x"))
    assert ripple2["rms_observer"] > rows["nominal"]["rms_observer"]
    # ... but hardly the thesis observer's, which is its contact bias
    assert rows["ideal sensor"]["rms_thesis_observer"] == pytest.approx(
        rows["nominal"]["rms_thesis_observer"], rel=0.02)
    no_load = next(r for k, r in rows.items() if k.startswith("measuring-only contact"))
    assert no_load["rms_thesis_observer"] == pytest.approx(no_load["rms_observer"], rel=1e-12)
    double = next(r for k, r in rows.items() if k.startswith("lever arm 2x"))
    assert double["rms_thesis_observer"] > rows["nominal"]["rms_thesis_observer"]
    assert double["rms_observer"] == pytest.approx(rows["nominal"]["rms_observer"], rel=0.1)
    low = next(r for k, r in rows.items() if k.startswith("observer lever 10% low"))
    assert low["rms_observer"] > rows["nominal"]["rms_observer"]
    # which law closes the loop hardly matters
    thesis_loop = rows["loop closed by the thesis' observer law"]
    assert thesis_loop["ratio"] == pytest.approx(rows["nominal"]["ratio"], rel=0.05)
    # the step-invariant derivative of the same run: same observers, larger error
    zoh = next(r for k, r in rows.items() if "zoh" in k)
    assert zoh["rms_observer"] == rows["nominal"]["rms_observer"]
    assert zoh["rms_derivative"] > 2 * rows["nominal"]["rms_derivative"]
    assert set(outcome.windows) == {"t < 1 s", "t >= 1 s"}


def test_progress_is_reported_per_simulation():
    study = VelocityEstimationStudy(position_sensor=PositionSensor(noise_std=1e-4, seed=3))
    calls = []
    study.run(progress=calls.append)
    assert calls == [1] * study.run_count
