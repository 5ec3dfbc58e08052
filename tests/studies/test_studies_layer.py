"""The studies compute, the report draws: scenarios load and run without the report.

A study's outcome carries :class:`FigureSpec` values (what each figure shows), and
:func:`forcekit.report.draw_figure` draws them; the panels' vocabulary belongs to
the scenario schema (``forcekit.studies.PANELS``).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

import forcekit
from forcekit import ParameterError
from forcekit.studies import PANELS, FigureSpec

SRC = str(Path(forcekit.__file__).resolve().parents[1])

# In a fresh interpreter: fig5.4's runs simulated (shortened), then every registered
# scenario built.  The report never loads; matplotlib loads only with python-control
# (the observer designs of the chapter-6 files place their poles with it).
PROBE = """
import dataclasses, json, sys

def loaded():
    return sorted(m for m in ("forcekit.report", "matplotlib", "control") if m in sys.modules)

from forcekit.studies import list_scenarios, load_scenario

sc = load_scenario("fig5.4")
sc = dataclasses.replace(sc, runs=tuple(dataclasses.replace(r, duration=0.5) for r in sc.runs),
                         checks=(), plot_until=None)
outcome = sc.run()
after_run = loaded()
built = {}
for name in list_scenarios():
    built[name] = [type(load_scenario(name)).__name__, loaded()]
print(json.dumps({
    "runs": [[r.label, float(r.result.t[-1])] for r in outcome.runs],
    "figures": [[f.stem, f.kind, sorted(f.data)] for f in outcome.figures],
    "after_run": after_run, "built": built,
}))
"""


@pytest.fixture(scope="module")
def fresh_interpreter() -> dict:
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(p for p in (SRC, os.environ.get("PYTHONPATH")) if p))
    done = subprocess.run([sys.executable, "-c", PROBE], capture_output=True, text=True, env=env,
                          timeout=300)
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout.strip().splitlines()[-1])


def test_a_scenario_runs_without_the_report_or_matplotlib(fresh_interpreter):
    runs = fresh_interpreter["runs"]
    assert len(runs) >= 2 and all(t == pytest.approx(0.5) for _, t in runs)
    assert fresh_interpreter["after_run"] == [], fresh_interpreter["after_run"]


def test_every_scenario_loads_without_the_report(fresh_interpreter):
    from forcekit.studies import STUDIES, list_scenarios

    built = fresh_interpreter["built"]
    assert list(built) == list(list_scenarios()) and set(STUDIES) <= set(built)
    assert built["fig5.4"][0] == "Scenario" and built["ch4"][0] == "Chapter4Study"
    for name, (_, loaded) in built.items():
        assert "forcekit.report" not in loaded, name
        # matplotlib comes only with python-control (its pole placement), never with a figure
        assert "matplotlib" not in loaded or "control" in loaded, (name, loaded)


def test_a_scenario_outcome_describes_its_figure(fresh_interpreter):
    [[stem, kind, keys]] = fresh_interpreter["figures"]
    assert (stem, kind) == ("fig5.4", "runs")
    assert keys == ["panels", "plot_until", "runs", "title"]


def test_the_report_draws_the_spec_of_a_scenario():
    from forcekit.report import draw_figure
    from forcekit.studies import load_scenario

    sc = load_scenario("fig5.4")
    spec = sc.figure(())
    assert spec.kind == "runs" and spec.data["panels"] == sc.panels and spec.data["title"] == (sc.figure_title or sc.title)
    with pytest.raises(ParameterError, match="at least one run"):
        draw_figure(spec)     # the drawer gets the spec's data: no runs, nothing to draw


def test_an_unknown_figure_kind_is_refused_by_name():
    from forcekit.report import FIGURE_KINDS, draw_figure

    with pytest.raises(ParameterError, match=r"figure kind 'nosuch' \(figure 'x'\).*runs"):
        draw_figure(FigureSpec("x", "nosuch"))
    assert {"runs", "popov", "pwa-cells", "ch4-validation", "velocity-estimates"} <= set(FIGURE_KINDS)


@pytest.mark.parametrize("field, value", [("stem", ""), ("kind", None), ("stem", 3)])
def test_figure_spec_needs_a_stem_and_a_kind(field, value):
    kwargs = {"stem": "fig", "kind": "runs", field: value}
    with pytest.raises(ParameterError, match=f"FigureSpec\\({field}="):
        FigureSpec(**kwargs)


def test_the_spec_holds_its_own_copy_of_the_data():
    data = {"runs": ()}
    spec = FigureSpec("fig", "runs", data)
    data["runs"] = None
    assert spec.data == {"runs": ()}


def test_the_panels_are_the_schema_s_and_the_report_uses_them():
    import forcekit.report as report

    assert report.PANELS is PANELS
    assert {"position", "velocity", "force", "control", "velocity_estimate",
            "position_reference"} <= set(PANELS)
    for label, signal in PANELS.values():
        assert label.endswith(")") and callable(signal)      # every axis names its unit
