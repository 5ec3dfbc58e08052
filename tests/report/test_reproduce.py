"""The reproduction report: files, their content, failing checks, and the figures."""

from __future__ import annotations

import json
import re

import pytest

from forcekit import DivergenceError, ParameterError
from forcekit.report import PANELS, plot_runs, reproduce
from forcekit.report import _reproduce
from forcekit.studies import ScenarioOutcome, list_scenarios, load_scenario

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"

SHORT = """
[scenario]
name = "short"
title = "A <short> run & a bound"
source = "test <source>"
duration = 0.5

[model]
preset = "irb2000_joint1"

[contact]
k = 5.0
lever_arm = 0.014

[surface]
position = 0.01

[reference]
value = 0.1

[controller]
type = "impedance"
K = 5.0
D = 1.0
Ti = 2.0

[[checks]]
id = "impossible"
run = "short"
quantity = "final.x3"
thesis = 99.0
atol = 0.001
source = "nowhere"
"""


@pytest.fixture(scope="module")
def report(tmp_path_factory, shared_load_scenario):
    """The whole report; its studies' outcomes are shared with the studies' own tests (conftest)."""
    out = tmp_path_factory.mktemp("reproduce")
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(_reproduce, "load_scenario", shared_load_scenario)
        return reproduce(out, progress=False)


def test_every_registered_scenario_is_reported(report):
    assert {o.name for o in report.scenarios} == set(list_scenarios())
    files = {p.name for p in report.out_dir.iterdir()}
    assert {"results.json", "index.html"} <= files
    for outcome in report.scenarios:
        # every figure a scenario made is a PNG named after it (the measured-data
        # scenario makes none when the data folder is absent)
        for spec in outcome.figures:
            assert (report.out_dir / f"{spec.stem}.png").read_bytes()[:8] == PNG_MAGIC
        if outcome.name != "measured-data":
            assert outcome.figures
    assert not [f for f in files if f.endswith(".tmp")]


def test_results_json_records_every_check(report):
    doc = json.loads((report.out_dir / "results.json").read_text())
    assert doc["passed"] is True and report.passed
    assert doc["forcekit_version"] and re.match(r"\d{4}-\d\d-\d\dT", doc["generated"])
    assert len(doc["checks"]) == len(report.checks) >= 6
    for c in doc["checks"]:
        for key in ("id", "name", "scenario", "quantity", "value", "unit", "comparison", "bound",
                    "thesis", "tolerance", "pass", "passed", "status", "outcome", "source", "text"):
            assert key in c, key
        assert c["tolerance"] and (isinstance(c["value"], float) or c["status"] == "skipped")
        assert (c["thesis"] is not None or "bound" in c["tolerance"] or "min" in c["tolerance"])
    fig54 = [c for c in doc["checks"] if c["scenario"] == "fig5.4" and c["thesis"] is not None]
    # Henriksson 2000, eqs. (5.5)-(5.6): x_inf = 8.5 / 7.5 rad, F_inf = 7.5 / 2.5 N
    assert sorted(c["thesis"] for c in fig54) == [2.5, 2.5, 7.5, 7.5, 7.5, 8.5]
    scen = {s["name"]: s for s in doc["scenarios"]}
    run = scen["fig5.4"]["runs"][0]
    assert run["label"] == "K=5, D=1" and run["params"]["K"] == 5.0
    assert set(run["final"]) == {"x1", "x2", "x3", "x4", "force"}
    assert run["predicted"] == {"x_inf": 8.5, "F_inf": 7.5}


def test_index_html_is_offline_and_complete(report):
    html = (report.out_dir / "index.html").read_text()
    assert "Henriksson" in html and "Observer-based Impedance Control in Robotics" in html
    for outcome in report.scenarios:
        for spec in outcome.figures:
            assert f'src="{spec.stem}.png"' in html
    assert not re.search(r"""(src|href)=["']?(https?:)?//""", html)
    assert html.count("<tr>") >= len(report.checks)
    # Figs 6.4-6.6's deflections and the thesis observer are declared not reproduced:
    # the banner counts them and never says "All checks pass"
    assert "All checks pass" not in html and "not reproduced (declared, with the reason)" in html
    assert 'href="#fig6.4"' in html and 'id="contents"' in html  # a table of contents


def test_failing_check_is_reported_and_text_is_escaped(tmp_path):
    path = tmp_path / "short.toml"
    path.write_text(SHORT)
    out = tmp_path / "out"
    summary = reproduce(out, scenarios=[path], progress=False)
    assert not summary.passed and [c.passed for c in summary.checks] == [False]
    doc = json.loads((out / "results.json").read_text())
    assert doc["passed"] is False and doc["checks"][0]["tolerance"] == {"atol": 0.001}
    html = (out / "index.html").read_text()
    assert "FAIL" in html and "Some checks fail" in html
    assert "A &lt;short&gt; run &amp; a bound" in html and "<short>" not in html
    assert (out / "short.png").read_bytes()[:8] == PNG_MAGIC


class _Diverging:
    name, title, source = "diverging", "always diverges", "test"

    def run(self, progress=None):
        raise DivergenceError("the closed loop diverged", time=1.0)


def test_an_error_leaves_no_files(tmp_path):
    out = tmp_path / "out"
    with pytest.raises(DivergenceError):
        reproduce(out, scenarios=["fig5.4", _Diverging()], progress=False)
    assert not out.exists() or not list(out.iterdir())


def test_plot_runs_draws_thesis_panels_and_references(study_outcome):
    outcome = study_outcome("fig5.6") if "fig5.6" in list_scenarios() else None
    fig54 = study_outcome("fig5.4")
    fig = plot_runs(fig54, panels=("position", "velocity", "force"), plot_until=5.0)
    axes = fig.axes
    assert [a.get_ylabel() for a in axes] == ["Position (rad)", "Velocity (rad/sec)", "Force (N)"]
    assert axes[-1].get_xlabel() == "time (sec)" and axes[-1].get_xlim() == (0.0, 5.0)
    styles = [line.get_linestyle() for line in axes[1].get_lines()]
    assert styles == ["-", "--", "-."]
    gray = [line for line in axes[0].get_lines() if line.get_label() == "surface xc"]
    assert len(gray) == 1
    assert fig54.title == axes[0].get_title()
    if outcome is not None:  # a direct-force run gets its force reference dotted
        fig = plot_runs(outcome, panels=("force",))
        assert ":" in [line.get_linestyle() for line in fig.axes[0].get_lines()]
    with pytest.raises(ParameterError, match="nosuch"):
        plot_runs(fig54, panels=("nosuch",))
    assert {"position", "velocity", "force"} <= set(PANELS)


def test_outcome_without_figures_is_fine(tmp_path):
    class Empty:
        name, title, source = "empty", "no runs", "test"

        def run(self, progress=None):
            return ScenarioOutcome(self.name, self.title, self.source, (), ())

    summary = reproduce(tmp_path, scenarios=[Empty()], progress=False)
    assert summary.passed and (tmp_path / "index.html").exists()


def test_every_check_has_a_class_and_the_banner_counts_each(report):
    from forcekit.studies import STATUSES

    doc = json.loads((report.out_dir / "results.json").read_text())
    counts = report.counts
    assert doc["counts"] == counts and doc["exit_status"] == report.exit_status
    assert counts["total"] == len(report.checks) == sum(
        counts[k] for k in ("reproduced", "assumption", "consistency", "not-reproduced", "failed",
                            "skipped"))
    assert counts["failed"] == 0 and min(counts[k] for k in (
        "reproduced", "assumption", "consistency", "not-reproduced")) > 0
    for c in doc["checks"]:
        assert c["status"] in STATUSES
        assert c["status"] != "assumption" or c["assumption"]
        assert c["status"] not in ("consistency", "not-reproduced", "skipped") or c["reason"]
        if c["status"] == "not-reproduced":  # never presented as a pass of the thesis number
            assert c["pass"] is False and c["outcome"] == "not reproduced"
    # what the notes admit is declared: Figs 6.4-6.6's deflections, the thesis' observer
    declared = {(c["scenario"], c["quantity"]) for c in doc["checks"] if c["status"] == "not-reproduced"}
    assert {("fig6.4", "deflection_at"), ("fig6.6", "deflection_at")} <= declared
    assert any(s == "velocity-estimation" for s, _ in declared)
    html = (report.out_dir / "index.html").read_text()
    for key, label in (("reproduced", "reproduced"), ("not-reproduced", "not reproduced (declared")):
        assert f"<li>{counts[key]} {label}" in html


def test_bounds_read_in_natural_form(report):
    by_id = {(c.scenario, c.id): c for c in report.checks}
    from forcekit.report._check_text import natural_form

    overshoot = by_id[("fig6.9", "overshoot of every force step < 20 % of the step")]
    assert re.fullmatch(r"step_overshoot [0-9.]+ % <= 20 %", natural_form(overshoot))
    fit = by_id[("ch4", "validation simulation fit >= 90 %")]
    assert re.fullmatch(r"simulation fit .* [0-9.]+ % >= 90 %", natural_form(fit))
    html = (report.out_dir / "index.html").read_text()
    assert "step_overshoot" in html and "&le; 20 %" in html and "&ge; 90 %" in html
