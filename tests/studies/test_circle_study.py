"""The circle studies: their metrics on synthetic data, RunOutcome.metrics in the run record."""

from __future__ import annotations

import json

import numpy as np
import pytest

from forcekit import ParameterError
from forcekit.studies import RunOutcome
from forcekit.studies._circle_metrics import (circle_metrics, drawing_mask, impedance_force_prediction,
                                              normal_stiffness, prediction_error, tangential_errors,
                                              velocity_rms_error)


# --- RunOutcome.metrics and the run record ------------------------------------------------------

class _Result:
    def final(self):
        return {"x1": 1.0, "x3": 2.0, "force": 3.0}


def test_a_run_without_metrics_has_the_record_it_had():
    from forcekit.report import run_record

    run = RunOutcome("a", {"K": 5.0}, _Result(), None)
    assert run.metrics == {}
    assert run_record(run) == {"label": "a", "params": {"K": 5.0},
                               "final": {"x1": 1.0, "x3": 2.0, "force": 3.0}, "predicted": None}


def test_the_run_record_prints_the_metrics():
    from forcekit.report import run_record

    run = RunOutcome("a", {}, _Result(), None, metrics={"normal_force_rms_error_N": np.float64(0.125),
                                                          "x": float("inf")})
    record = run_record(run)
    assert record["metrics"] == {"normal_force_rms_error_N": 0.125, "x": "inf"}
    json.dumps(record, allow_nan=False)


def test_a_result_without_final_is_recorded_with_final_none():
    from forcekit.report import run_record

    run = RunOutcome("a", {}, object(), None, metrics={"m": 1.0})
    assert run_record(run)["final"] is None and run_record(run)["metrics"] == {"m": 1.0}


def test_run_outcomes_do_not_share_their_metrics():
    a, b = RunOutcome("a", {}, None, None), RunOutcome("b", {}, None, None)
    assert a.metrics is not b.metrics


# --- the metrics on synthetic data --------------------------------------------------------------

D = np.array([0.0, np.cos(np.radians(5.0)), np.sin(np.radians(5.0))])   # a tilted normal


def test_the_tangential_error_drops_the_normal_part():
    p = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 0.0]])
    u = np.cross(D, [1.0, 0.0, 0.0])
    r = np.array([0.003 * D + 0.004 * u, 0.002 * np.array([1.0, 0.0, 0.0])])
    np.testing.assert_allclose(tangential_errors(p, r, D), [0.004, 0.002], rtol=1e-12)


def test_the_normal_stiffness_is_the_compliance_along_the_normal():
    assert normal_stiffness(500.0, D) == pytest.approx(500.0, rel=1e-12)
    K = (1000.0, 400.0, 200.0)
    expected = 1.0 / (D[1] ** 2 / 400.0 + D[2] ** 2 / 200.0)
    assert normal_stiffness(K, D) == pytest.approx(expected, rel=1e-12)
    with pytest.raises(ParameterError, match="positive definite"):
        normal_stiffness((1.0, 0.0, 1.0), D)


def test_the_prediction_is_eq_5_6_along_the_normal():
    # K = 500, k = 5000: F = K k / (K + k) delta; out of contact: zero
    depth = np.array([0.011, 0.0, -0.002])
    np.testing.assert_allclose(impedance_force_prediction(500.0, 5000.0, D, depth),
                               [500 * 5000 / 5500 * 0.011, 0.0, 0.0], rtol=1e-12)


def test_the_prediction_error_is_the_largest_deviation_relative_to_the_mean():
    pred = np.array([4.0, 5.0, 6.0, 100.0])
    force = np.array([4.5, 5.0, 5.7, 0.0])
    mask = np.array([True, True, True, False])
    worst, typical = prediction_error(force, pred, mask)
    assert worst == pytest.approx(0.5 / 5.0, rel=1e-12)
    assert typical == pytest.approx(np.sqrt((0.25 + 0.09) / 3) / 5.0, rel=1e-12)


def test_the_velocity_error_is_the_rms_of_the_vector_error():
    est = np.array([[1.0, 1.0], [0.0, 0.0], [9.0, 9.0]])
    true = np.array([[1.0, 0.0], [0.0, 2.0], [0.0, 0.0]])
    mask = np.array([True, True, False])
    assert velocity_rms_error(est, true, mask) == pytest.approx(np.sqrt((1.0 + 4.0) / 2), rel=1e-12)


def test_the_window_must_hold_a_sample():
    with pytest.raises(ParameterError, match="window_start_s"):
        drawing_mask([0.0, 1.0], 2.0)


def test_circle_metrics_on_a_synthetic_drawing():
    # a circle in the vertical plane drawn 1 mm off in the board's plane, the force 5 N + 0.1 sin
    t = np.linspace(0.0, 2.0, 2001)
    u = np.array([1.0, 0.0, 0.0])
    v = np.array([0.0, 0.0, 1.0])
    centre = np.array([0.0, 0.5, 0.3])

    def ref(ti):
        return centre + 0.05 * (np.cos(np.pi * ti) * u + np.sin(np.pi * ti) * v)

    r = np.array([ref(ti) for ti in t])
    p = r + 0.001 * u + 0.002 * D            # 1 mm along the board, 2 mm into it
    force = 5.0 + 0.1 * np.sin(2 * np.pi * t)
    surface = centre - 0.01 * D

    def depth(x):
        return float(D @ (np.asarray(x) - surface))

    metrics, series = circle_metrics(
        t=t, tool_position_m=p, normal_force_N=force, reference=ref, push_direction=D, depth=depth,
        force_reference_N=5.0, window_start_s=1.0, velocity_estimate_rad_s=np.ones((t.size, 3)),
        true_velocity_rad_s=np.zeros((t.size, 3)), impedance_K_N_per_m=500.0,
        board_stiffness_N_per_m=5000.0)
    mask = t >= 1.0
    assert metrics["normal_force_reference_N"] == 5.0
    assert metrics["normal_force_rms_error_N"] == pytest.approx(
        np.sqrt(np.mean((0.1 * np.sin(2 * np.pi * t[mask])) ** 2)), rel=1e-12)
    assert metrics["tangential_rms_error_m"] == pytest.approx(0.001, rel=1e-9)
    assert metrics["velocity_rms_error_rad_s"] == pytest.approx(np.sqrt(3.0), rel=1e-12)
    assert metrics["velocity_rms_rad_s"] == 0.0
    # depth of the reference: 10 mm at the centre plus the circle's climb up the tilted board
    expected_depth = 0.01 + 0.05 * np.sin(np.pi * t) * D[2]
    np.testing.assert_allclose(series["reference_depth"], expected_depth, atol=1e-15)
    pred = 500 * 5000 / 5500 * expected_depth
    np.testing.assert_allclose(series["predicted_force"], pred, rtol=1e-12)
    assert metrics["impedance_force_prediction_error"] == pytest.approx(
        np.abs(force - pred)[mask].max() / pred[mask].mean(), rel=1e-12)
    assert metrics["normal_force_predicted_spread_N"] == pytest.approx(
        pred[mask].max() - pred[mask].min(), rel=1e-12)
    assert metrics["window_start_s"] == 1.0 and metrics["window_end_s"] == 2.0


# --- the figure ---------------------------------------------------------------------------------

def test_the_circle_figure_draws_force_error_path_and_image():
    import io

    from matplotlib.image import imsave

    from forcekit.report import draw_figure
    from forcekit.studies import FigureSpec

    t = np.linspace(0.0, 2.0, 201)
    phi = np.pi * t
    uv = 0.05 * np.column_stack([np.cos(phi), np.sin(phi)])
    buf = io.BytesIO()
    imsave(buf, np.zeros((4, 6, 3)), format="png")
    data = {"title": "circle", "law": "hybrid", "t": t, "normal_force": 5.0 + 0.1 * np.sin(phi),
            "force_reference_N": 5.0, "window_start_s": 1.0, "tangential_error": 1e-3 * np.ones_like(t),
            "drawn_uv": uv * 1.01, "reference_uv": uv, "predicted_force": 5.0 + 0 * t,
            "image_png": buf.getvalue(), "image_note": ""}
    fig = draw_figure(FigureSpec("circle-test", "circle", data))
    assert len(fig.axes) == 4
    force_lines = fig.axes[0].get_lines()
    np.testing.assert_array_equal(force_lines[0].get_ydata(), data["normal_force"])
    np.testing.assert_array_equal(force_lines[2].get_ydata(), data["predicted_force"])
    # the path is drawn in millimetres, over the drawing window only
    drawn = fig.axes[2].get_lines()[1]
    np.testing.assert_allclose(drawn.get_xdata(), 1e3 * data["drawn_uv"][t >= 1.0, 0])
    assert fig.axes[3].images[0].get_array().shape[:2] == (4, 6)


# --- the study's set-up -------------------------------------------------------------------------

def test_a_circle_study_refuses_an_unknown_law_or_tilt_by_name():
    from forcekit.studies._circle_study import CircleStudy

    with pytest.raises(ParameterError, match="law = 'force'.*impedance, direct, hybrid, parallel"):
        CircleStudy("force", 5)
    with pytest.raises(ParameterError, match="tilt_deg = 7.*0, 5, 10"):
        CircleStudy("hybrid", 7)


def test_the_circle_lies_in_the_arms_vertical_plane_and_the_board_axes_in_its_plane():
    from forcekit.studies._circle_setup import board_axes, circle_axes

    class Board:
        push_direction = np.array([0.0, np.cos(np.radians(10.0)), -np.sin(np.radians(10.0))])

    d = Board.push_direction
    u, v = circle_axes(d)
    np.testing.assert_allclose(u, [1.0, 0.0, 0.0], atol=1e-15)
    np.testing.assert_allclose(v, [0.0, 0.0, 1.0], atol=1e-15)
    e1, e2 = board_axes(Board())
    np.testing.assert_allclose([e1 @ d, e2 @ d, e1 @ e2], 0.0, atol=1e-15)
    np.testing.assert_allclose(e1, [1.0, 0.0, 0.0], atol=1e-15)
    assert e2[2] > 0.98 and e2[1] > 0          # up the board, leaning away
    with pytest.raises(ParameterError, match="push_direction"):
        circle_axes([0.0, 0.0, -1.0])


# --- real runs ----------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def hybrid_5deg(study_outcome):
    # the outcome is the session's (shared with the report's test); the study, built again, has
    # the same set-up (the arm, the board, the trajectory and the law are deterministic)
    from forcekit.studies import load_scenario

    return load_scenario("circle-hybrid-5deg"), study_outcome("circle-hybrid-5deg")


def test_hybrid_control_at_5_degrees_meets_the_done_when(hybrid_5deg):
    _, outcome = hybrid_5deg
    (run,) = outcome.runs
    m = run.metrics
    assert m["normal_force_reference_N"] == 5.0
    assert m["normal_force_rms_error_N"] < 0.05 * 5.0
    assert m["tangential_rms_error_m"] < 0.002
    assert m["velocity_rms_error_rad_s"] < 0.05 * m["velocity_rms_rad_s"]
    # the window is the drawing: one full turn after the ramp-in
    assert m["window_end_s"] - m["window_start_s"] == pytest.approx(3.0, abs=1e-9)
    assert outcome.passed and {c.outcome for c in outcome.checks} == {"pass"}
    done_when = [c for c in outcome.checks if c.status == "assumption"]
    assert len(done_when) == 2


def test_the_metrics_are_the_recorded_signals_own(hybrid_5deg):
    # recomputed here from the task result, independently of the study's bookkeeping
    study, outcome = hybrid_5deg
    (run,) = outcome.runs
    res, traj, board = run.result, study.setup["trajectory"], study.setup["board"]
    window = res.t >= run.metrics["window_start_s"]
    d = board.push_direction
    e = res.tool_position - np.array([traj.position(t) for t in res.t])
    e_plane = e - np.outer(e @ d, d)
    assert run.metrics["tangential_rms_error_m"] == pytest.approx(
        np.sqrt(np.mean(np.sum(e_plane[window] ** 2, axis=1))), rel=1e-12)
    assert run.metrics["normal_force_rms_error_N"] == pytest.approx(
        np.sqrt(np.mean((res.normal_force[window] - 5.0) ** 2)), rel=1e-12)


def test_the_run_record_and_the_figure_of_a_real_run(hybrid_5deg):
    from forcekit.report import draw_figure, run_record

    _, outcome = hybrid_5deg
    record = run_record(outcome.runs[0])
    text = json.dumps(record, allow_nan=False)
    assert record["final"] is None and record["params"]["type"] == "hybrid"
    assert json.loads(text)["metrics"]["normal_force_reference_N"] == 5.0
    (spec,) = outcome.figures
    assert spec.kind == "circle" and spec.stem == "circle-hybrid-5deg"
    fig = draw_figure(spec)
    assert fig.axes[0].get_lines()[0].get_ydata().shape == outcome.runs[0].result.t.shape
    # the arm at the board where offscreen rendering works, else a note in its place
    assert spec.data["arm"] is outcome.runs[0].controller.arm and spec.data["pose_rad"].shape == (3,)
    assert bool(fig.axes[3].images) != bool(fig.axes[3].texts)
    if fig.axes[3].texts:
        assert "offscreen rendering" in fig.axes[3].texts[0].get_text()


def test_the_study_serves_forcekit_run_with_a_fresh_backend(hybrid_5deg):
    from forcekit.multibody import MujocoArm
    from forcekit.runtime import run_loop

    study, _ = hybrid_5deg
    (spec,) = study.runs
    assert spec.reference == 0.0 and spec.duration == pytest.approx(4.3)
    a, b = spec.backend(), spec.backend()
    assert isinstance(a, MujocoArm) and a is not b and a.arm is study.setup["arm"]
    report = run_loop(spec.controller, a, duration=0.05, clock="simulated")
    assert report.fault is None
    # it started at the study's start pose, the pen 5 mm off the board
    np.testing.assert_allclose(a.q[0], study.setup["q0"], atol=1e-12)
    assert study.setup["board"].depth(a.tool_position[0]) == pytest.approx(-0.005, abs=1e-6)


@pytest.mark.slow
def test_every_circle_study_passes_its_checks():
    from forcekit.studies import load_scenario
    from forcekit.studies._circle_study import LAWS, TILTS

    for law in LAWS:
        for tilt in TILTS:
            outcome = load_scenario(f"circle-{law}-{tilt}deg").run()
            assert outcome.passed, [(c.id, c.value) for c in outcome.checks if c.failed]
            m = outcome.runs[0].metrics
            if law == "impedance" and tilt > 0:
                # Fig 5.6: the impedance's force wanders with the board's distance ...
                assert m["normal_force_spread_N"] > 0.5 * FORCE_SPREAD_OF_TILT[tilt]
            elif law != "impedance":
                # ... where the force laws hold it
                assert m["normal_force_spread_N"] < 0.25 * FORCE_SPREAD_OF_TILT[max(tilt, 5)]


# the impedance's predicted spread, 2 r sin(tilt) K_n k/(K_n + k), about (K_n ~ 500 N/m, k = 5000 N/m)
FORCE_SPREAD_OF_TILT = {t: 2 * 0.05 * np.sin(np.radians(t)) * 500 * 5000 / 5500 for t in (5, 10)}
