"""`forcekit simulate circle-...`: the circle studies through the command line."""

from __future__ import annotations

import json

import pytest

from forcekit import studies


def _cli(*args: str):
    from typer.testing import CliRunner

    from forcekit.cli import app

    r = CliRunner().invoke(app, list(args), prog_name="forcekit")
    if r.exception is not None and not isinstance(r.exception, SystemExit):
        raise r.exception
    return r


def test_the_twelve_circle_studies_are_registered_for_simulate_and_run():
    from forcekit.studies import load_scenario

    names = [f"circle-{law}-{tilt}deg" for law in ("impedance", "direct", "hybrid", "parallel")
             for tilt in (0, 5, 10)]
    assert [n for n in studies.STUDIES if n.startswith("circle-")] == names
    for name in names:
        study = load_scenario(name)
        assert study.name == name and set(study.commands) == {"reproduce", "simulate", "run"}
        assert "Figs 5.6-5.8" in study.title and "ch. 8" in study.source


@pytest.mark.slow
def test_simulate_json_reports_the_circle_metrics_per_run():
    r = _cli("simulate", "circle-hybrid-5deg", "--json")
    document = json.loads(r.stdout)
    assert document["scenario"] == "circle-hybrid-5deg"
    (run,) = document["runs"]
    metrics = run["metrics"]
    assert metrics["normal_force_reference_N"] == 5.0
    for key in ("normal_force_rms_error_N", "tangential_rms_error_m", "velocity_rms_error_rad_s"):
        assert isinstance(metrics[key], float) and metrics[key] >= 0.0
    checks = {c["id"]: c for c in document["checks"]}
    assert checks["normal-force RMS error (hybrid, 5 deg)"]["value"] == pytest.approx(
        metrics["normal_force_rms_error_N"] / 5.0, rel=1e-12)
    assert r.exit_code == (0 if document["passed"] else 1)
