"""The sampled-loop study: verdicts and k ranges beside the continuous ones, with honest checks."""

from __future__ import annotations

import pytest

from forcekit.studies import STUDIES, load_scenario
from forcekit.studies._sampled_study import SampledLoopStudy


def test_registered_for_reproduce():
    assert "sampled-loop" in STUDIES
    assert load_scenario("sampled-loop").name == "sampled-loop"


def test_p_loop_sampled_beside_continuous():
    out = SampledLoopStudy(include=(1,), rtol=0.2, k_max=2000.0).run()
    row = out.rows[0]
    assert row["continuous at k"] == "certified" and row["sampled at k"] == "certified"
    lo, hi = row["sampled k range"]
    assert lo == 1.0 and 5.0 <= hi < row["simulated boundary"] <= row["sampled spectral limit"] * 1.01
    assert out.rows[-1]["sampled at k"] == "not certified"      # the lever-arm row, with its reason
    assert "not piecewise affine" in out.rows[-1]["sampled reason"]
    assert all(c.passed for c in out.checks), [c.id for c in out.checks if not c.passed]


@pytest.mark.slow
def test_whole_study_passes_and_draws():
    from forcekit.report import draw_figure

    out = SampledLoopStudy().run()
    assert out.passed
    fig = draw_figure(out.figures[0])
    assert fig.axes
