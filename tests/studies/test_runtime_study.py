"""The runtime-loop scenario of the report."""

from __future__ import annotations

import numpy as np
import pytest

from forcekit.studies._runtime_study import FORCE_LIMIT, RuntimeStudy
from forcekit.studies import list_scenarios, load_scenario


@pytest.fixture(scope="module")
def outcome():
    return RuntimeStudy(realtime_seconds=0.2).run()


def test_registered():
    assert "runtime-loop" in list_scenarios()
    assert isinstance(load_scenario("runtime-loop"), RuntimeStudy)


def test_every_check_passes_and_compares(outcome):
    assert outcome.passed and len(outcome.checks) == 4
    same = [c for c in outcome.checks if c.id.startswith("loop = simulator")]
    assert len(same) == 2 and all(c.value == 0.0 and c.tolerance == {"bound": 0.0} for c in same)


def test_stop_figure_and_notes(outcome):
    assert "Protective stop at t =" in outcome.notes and f"> {FORCE_LIMIT:g} N" in outcome.notes
    from forcekit.report import draw_figure

    spec = outcome.figures[0]
    fig = draw_figure(spec)
    assert spec.stem == "runtime-loop" and len(fig.axes) == 3
    force = fig.axes[1].lines[0].get_ydata()
    assert force[-1] > FORCE_LIMIT and np.all(force[:-1] <= FORCE_LIMIT)


def test_a_failed_cut_would_fail(tmp_path):
    # the crash check compares: a log whose cut lands before any batch cannot pass
    from forcekit.runtime import FlightRecorder
    path = tmp_path / "tiny.fklog"
    with FlightRecorder(path, [("t", "float64")], batch_rows=1000) as rec:
        for i in range(10):
            rec.append((i,))
    assert not RuntimeStudy._cut_log(path, tmp_path).passed
