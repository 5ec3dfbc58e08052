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

def test_the_circle_figure_draws_force_error_and_path():
    from forcekit.report import draw_figure, figure_png
    from forcekit.studies import FigureSpec

    t = np.linspace(0.0, 2.0, 201)
    phi = np.pi * t
    uv = 0.05 * np.column_stack([np.cos(phi), np.sin(phi)])
    data = {"title": "circle", "law": "hybrid", "t": t, "normal_force": 5.0 + 0.1 * np.sin(phi),
            "force_reference_N": 5.0, "window_start_s": 1.0, "tangential_error": 1e-3 * np.ones_like(t),
            "drawn_uv": uv * 1.01, "reference_uv": uv, "predicted_force": 5.0 + 0 * t,
            "image_png": None, "image_note": "offscreen rendering unavailable here"}
    fig = draw_figure(FigureSpec("circle-test", "circle", data))
    assert len(fig.axes) == 4
    force_lines = fig.axes[0].get_lines()
    np.testing.assert_array_equal(force_lines[0].get_ydata(), data["normal_force"])
    assert any("offscreen" in txt.get_text() for txt in fig.axes[3].texts)
    png = figure_png(fig)
    # an image in place of the note, decoded from PNG bytes
    fig2 = draw_figure(FigureSpec("circle-test", "circle", {**data, "image_png": png}))
    assert fig2.axes[3].images and not fig2.axes[3].texts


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
