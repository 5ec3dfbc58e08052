"""The thesis-fidelity readings: Fig C.4's 0.07 and Fig C.8's 0.09 as l_r = l1 + l3 of a design."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from forcekit._core.errors import ParameterError
from forcekit.control import lqr_design
from forcekit.models import irb2000_joint1
from forcekit.studies import list_scenarios, load_scenario, within_tolerance
from forcekit.studies._fidelity import (DEFLECTION_READING_TOLERANCE, FIG_C4_GAIN, FIG_C8_GAIN,
                                        ForceGainReading, InnerLoopReading, design_for_printed_gain,
                                        reference_gain)


@pytest.fixture(scope="module")
def joint():
    return irb2000_joint1()


@pytest.fixture(scope="module")
def force_gain(study_outcome):
    return study_outcome("reading-force-gain")   # ForceGainReading(), as registered


@pytest.fixture(scope="module")
def inner_loop(study_outcome):
    return study_outcome("reading-fig6.9")   # InnerLoopReading(), as registered


def _by_id(outcome):
    return {c.id: c for c in outcome.checks}


# --- published numbers: the gains of Figs C.4 and C.8 --------------------------------------

def test_l_r_of_the_k5_and_k8_designs_are_the_printed_gains(joint):
    # Henriksson 2000, Fig C.4 prints 0.07 in the force path, Fig C.8 "0.09" on the block l_r;
    # l1 + l3 of the designs (6.1)-(6.2), D = 1, R = 1000, are 0.0708 (K = 5) and 0.0895 (K = 8)
    lr5 = reference_gain(lqr_design(joint, K=5, D=1, R=1000))
    lr8 = reference_gain(lqr_design(joint, K=8, D=1, R=1000))
    assert round(lr5, 4) == 0.0708 and round(lr5, 2) == FIG_C4_GAIN == 0.07
    assert round(lr8, 4) == 0.0895 and round(lr8, 2) == FIG_C8_GAIN == 0.09
    # the thesis' own K = 40 design: l1 + l3 = 40 c = 40 * 0.005 (sec. 6.3)
    assert reference_gain(lqr_design(joint, K=40, D=1, R=1000)) == pytest.approx(0.2, abs=5e-5)


def test_l_r_is_the_unit_stationary_gain_of_6_10(joint):
    # two computations: l1 + l3 against the design's lr = 1 / (e3^T (-(A - B L))^-1 B), and the
    # static gain from r to the arm position of x' = (A - B L) x + B l_r r
    for K in (5.0, 8.0, 40.0):
        d = lqr_design(joint, K=K, D=1, R=1000)
        lr = reference_gain(d)
        assert lr == pytest.approx(d.lr, rel=1e-10)
        A, B = np.asarray(joint.A), np.asarray(joint.B).reshape(-1)
        x = np.linalg.solve(A - np.outer(B, d.L), -B * lr)
        assert x[2] == pytest.approx(1.0, rel=1e-9) and x[0] == pytest.approx(1.0, rel=1e-9)


def test_the_design_is_the_whole_weight_nearest_the_printed_gain(joint):
    d5, lr5 = design_for_printed_gain(joint, FIG_C4_GAIN)
    d8, lr8 = design_for_printed_gain(joint, FIG_C8_GAIN)
    assert (d5.K, d8.K) == (5.0, 8.0)            # K = 5: the compliance design of Figs 6.7-6.8
    assert lr5 == reference_gain(d5) and lr8 == reference_gain(d8)
    with pytest.raises(ParameterError, match="weights"):
        design_for_printed_gain(joint, 0.07, weights=())


# --- the force-gain reading of Figs 6.4-6.6 ------------------------------------------------

def test_registered_as_studies():
    names = list_scenarios()
    assert "reading-force-gain" in names and "reading-fig6.9" in names
    assert isinstance(load_scenario("reading-force-gain"), ForceGainReading)
    assert isinstance(load_scenario("reading-fig6.9"), InnerLoopReading)


def test_labelled_as_hypotheses_not_fits(force_gain, inner_loop):
    for outcome in (force_gain, inner_loop):
        assert "Hypothesis, not a fit" in outcome.title and "not a fit" in outcome.notes
        # nothing here is a plain reproduction: every thesis comparison states the hypothesis
        for c in outcome.checks:
            assert c.status in ("assumption", "consistency"), c.id
            assert "hypothesis" in (c.assumption + c.reason) or "reading" in c.assumption, c.id


def test_hypothesis_deflections_are_the_thesis_readings(force_gain):
    by_id = _by_id(force_gain)
    assert force_gain.passed and len(by_id) == 5
    k40 = by_id["hypothesis K=40: deflection during the push as Figs 6.4/6.5 (about -20 rad)"]
    k30 = by_id["hypothesis K=30: deflection during the push as Fig 6.6 (about -22 rad)"]
    assert k40.outcome == k30.outcome == "pass"
    assert -20.0 - 2.5 <= k40.value <= -20.0 + 2.5 and k40.tolerance == {"atol": DEFLECTION_READING_TOLERANCE}
    assert -22.0 - 2.5 <= k30.value <= -22.0 + 2.5
    assert k30.value < k40.value                  # K = 30 yields more (Fig 6.6)
    assert by_id["hypothesis K=40: deflection = static gain of the closed loop"].value <= 0.01


def test_today_s_law_would_not_pass_the_hypothesis_check(force_gain):
    # the same check on today's run (c = (l1 + l3)/K = 0.005) fails: the reading is what moves it
    runs = {r.label: r for r in force_gain.runs}
    today = runs["today K=40"].result
    i = int(np.searchsorted(today.t, 10.99))
    assert today.x[i, 2] == pytest.approx(-3.14, abs=0.01)
    assert not within_tolerance(float(today.x[i, 2]), -20.0, {"atol": DEFLECTION_READING_TOLERANCE})
    assert runs["today K=40"].params["c"] == pytest.approx(0.005, rel=1e-3)
    assert runs["hypothesis K=40"].params["c"] == pytest.approx(0.0708, abs=5e-5)


def test_compliance_deflects_less_than_impedance_only_under_the_hypothesis(force_gain):
    by_id = _by_id(force_gain)
    contrast = by_id["compliance K=5 deflects less than impedance K=40 under the hypothesis "
                     "(|deflection| ratio < 1)"]
    assert contrast.outcome == "pass" and contrast.value < 0.5
    runs = {r.label: r for r in force_gain.runs}

    def deflection(label):
        r = runs[label].result
        return abs(r.x[int(np.searchsorted(r.t, 10.99)), 2])

    # today compliance control deflects more than impedance control (fig6.7 declares it)
    assert deflection("today compliance K=5") > deflection("today K=40")
    assert deflection("today compliance K=5") < deflection("hypothesis K=40")


def test_force_gain_figure(force_gain):
    from forcekit.report import draw_figure

    [spec] = force_gain.figures
    assert (spec.stem, spec.kind) == ("reading-force-gain", "readings")
    fig = draw_figure(spec)
    assert len(fig.axes) == 4                      # two readings x (control, position)
    # row-major: the position panels are axes 2 and 3; the thesis' readings marked in both
    for ax in fig.axes[2:]:
        levels = {float(line.get_ydata()[0]) for line in ax.get_lines() if len(set(line.get_ydata())) == 1}
        assert {-20.0, -22.0} <= levels


# --- the inner-loop reading of Fig 6.9 ----------------------------------------------------

def test_fig69_with_the_k8_inner_loop(inner_loop, joint):
    by_id = _by_id(inner_loop)
    assert inner_loop.passed and len(by_id) == 4
    runs = {r.label: r for r in inner_loop.runs}
    hyp, today = runs["hypothesis K=8"], runs["today K=40"]
    assert hyp.controller.reference_gain_value == pytest.approx(0.0895, abs=5e-5)
    assert today.controller.reference_gain_value == pytest.approx(0.2, abs=5e-5)
    # only the inner loop differs: the outer loop, limits and steps are fig6.9's
    assert dataclasses.replace(hyp.controller, feedback=today.controller.feedback) == today.controller
    assert by_id["hypothesis K=8: force settles to every reference step (< 1 % at the end of each "
                 "interval)"].value < 0.01
    assert by_id["hypothesis K=8: overshoot of every force step < 20 % of the step"].value < 0.2
    # the softer inner loop does not saturate the torque (so fig6.9's torque check is not carried)
    assert np.max(np.abs(hyp.result.u[:-1])) < hyp.controller.torque_limit - 0.1
    assert np.max(np.abs(today.result.u[:-1])) == pytest.approx(today.controller.torque_limit)
    assert not any("torque" in c.quantity for c in inner_loop.checks)


def test_fig69_figure_and_drawer_errors(inner_loop):
    from forcekit.report import draw_figure
    from forcekit.report._reading_figures import plot_readings

    [spec] = inner_loop.figures
    fig = draw_figure(spec)
    assert len(fig.axes) == 6                      # two readings x (r, position, force)
    # the replayed inner-loop reference r reaches the 27 rad limit in both columns
    for ax in fig.axes[:2]:
        assert max(np.nanmax(line.get_ydata()) for line in ax.get_lines()) == pytest.approx(27.0)
    run = inner_loop.runs[0]
    with pytest.raises(ParameterError, match="panels"):
        plot_readings([("a", [run])], panels=("position", "no-such-panel"))
    with pytest.raises(ParameterError, match="columns"):
        plot_readings([("a", [])], panels=("position",))
