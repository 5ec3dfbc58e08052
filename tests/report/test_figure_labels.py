"""Figures say what they show: units on axes, "simulated" for simulated data, nothing clipped.

Checked on the matplotlib Figure objects (after drawing them on the Agg canvas),
not on the PNG files: the sensitivity figure of the velocity-estimation study,
the chapter-4 figures (Henriksson 2000, Figs 4.2-4.7, here drawn from simulated
experiments), the pole-zero plots and the stability map.
"""

from __future__ import annotations

import re
import types

import numpy as np
import pytest
from matplotlib.colors import to_rgb

from forcekit.studies import MapSpec, run_map
from forcekit.identification import pole_zero_map
from forcekit.identification._validation import plot_pole_zero as plot_pole_zero_maps
from forcekit.report import _chapter4_figures as ch4
from forcekit.report import plot_map, plot_sensitivity
from forcekit.studies._velocity_study import VelocityEstimationStudy
from forcekit.studies import load_scenario

#: a unit in parentheses at the end of an axis label: "(sec)", "(s)", "(1/s)", "(rad/s)"
UNIT = re.compile(r"\([^()]*[A-Za-z][^()]*\)\s*$")


def _outside(fig) -> list[str]:
    """The drawn artists whose extent leaves the figure (by more than half a pixel).

    Each axes' tight box holds everything it draws (tick labels, axis labels,
    title, legend); the figure's own legends and texts are checked one by one.
    """
    if not hasattr(fig.canvas, "get_renderer"):      # a Figure() without a canvas of its own
        from matplotlib.backends.backend_agg import FigureCanvasAgg

        FigureCanvasAgg(fig)
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    box = fig.bbox
    drawn = [(f"axes {i} ({ax.get_title() or ax.get_xlabel() or ax.get_ylabel()!r})",
              ax.get_tightbbox(renderer)) for i, ax in enumerate(fig.axes) if ax.get_visible()]
    drawn += [(f"figure text {t.get_text()!r}", t.get_window_extent(renderer))
              for t in [*fig.texts, *([fig._suptitle] if fig._suptitle else [])]
              if t.get_visible() and t.get_text().strip()]
    drawn += [(f"figure legend {i}", leg.get_window_extent(renderer))
              for i, leg in enumerate(fig.legends)]
    return [f"{name} at {tuple(round(v, 1) for v in e.extents)} outside {tuple(box.extents)}"
            for name, e in drawn
            if e.x0 < box.x0 - 0.5 or e.y0 < box.y0 - 0.5 or e.x1 > box.x1 + 0.5
            or e.y1 > box.y1 + 0.5]


def _legend_and_title_texts(fig) -> list[str]:
    out = []
    for ax in fig.axes:
        out.append(ax.get_title())
        legend = ax.get_legend()
        if legend is not None:
            out.extend(t.get_text() for t in legend.get_texts())
    out.extend(t.get_text() for legend in fig.legends for t in legend.get_texts())
    if fig._suptitle is not None:
        out.append(fig._suptitle.get_text())
    return [s for s in out if s]


# --- the sensitivity figure ---------------------------------------------------------------

def _sensitivity_cases():
    """The study's own case labels with ratios spread over the axis as in the report."""
    labels = [c.label for c in VelocityEstimationStudy().cases()]
    assert len(labels) > 8 and max(map(len, labels)) > 40     # long labels are the hard case
    ratios = np.geomspace(1.1, 263.0, len(labels))
    return [types.SimpleNamespace(label=lab, ratio=float(r), thesis_ratio=float(0.3 + 0.02 * i))
            for i, (lab, r) in enumerate(zip(labels, ratios))]


def test_sensitivity_figure_has_no_clipped_text():
    fig = plot_sensitivity(_sensitivity_cases(), required_ratio=3.0)
    assert _outside(fig) == []
    # every case is still named on the axis (wrapped, not dropped)
    ax = fig.axes[0]
    ticks = [t.get_text().replace("\n", " ") for t in ax.get_yticklabels()]
    assert ticks == [c.label for c in _sensitivity_cases()]


# --- chapter 4 --------------------------------------------------------------------------

@pytest.fixture(scope="module")
def ch4_outcome(study_outcome):
    return study_outcome("ch4")


CH4_PLOTS = (ch4.plot_step_response, ch4.plot_prbs, ch4.plot_bode, ch4.plot_pole_zero,
             ch4.plot_validation)


@pytest.mark.parametrize("plot", CH4_PLOTS, ids=lambda f: f.__name__)
def test_ch4_axes_have_units(ch4_outcome, plot):
    fig = plot(ch4_outcome)
    labels = [lab for ax in fig.axes for lab in (ax.get_xlabel(), ax.get_ylabel()) if lab]
    assert labels
    assert [lab for lab in labels if not UNIT.search(lab)] == []
    assert _outside(fig) == []


@pytest.mark.parametrize("plot", CH4_PLOTS, ids=lambda f: f.__name__)
def test_ch4_simulated_data_are_called_simulated(ch4_outcome, plot):
    # every record of the chapter-4 study is a simulated experiment
    texts = _legend_and_title_texts(plot(ch4_outcome))
    assert [t for t in texts if re.search(r"\bmeasured\b|\btrue\b", t, re.I)] == []


def test_ch4_data_curves_say_simulated(ch4_outcome):
    for plot in (ch4.plot_step_response, ch4.plot_validation, ch4.plot_bode, ch4.plot_pole_zero):
        texts = _legend_and_title_texts(plot(ch4_outcome))
        assert any("simulated" in t for t in texts), (plot.__name__, texts)


def test_ch4_pole_zero_axes_are_the_s_plane(ch4_outcome):
    ax = ch4.plot_pole_zero(ch4_outcome).axes[0]
    assert ax.get_xlabel() == "Re s (1/s)"
    assert ax.get_ylabel() == "Im s (rad/s)"


# --- pole-zero plots of the identification tools ----------------------------------------------

def test_pole_zero_plot_labels_the_plane(preset):
    s_plane = plot_pole_zero_maps(pole_zero_map(preset)).axes[0]
    assert s_plane.get_xlabel().startswith("Re s") and UNIT.search(s_plane.get_xlabel())
    assert s_plane.get_ylabel().startswith("Im s") and UNIT.search(s_plane.get_ylabel())
    z = pole_zero_map(preset.discretize(0.005)) if hasattr(preset, "discretize") else None
    if z is None:
        import control

        z = pole_zero_map(control.c2d(preset.to_statespace(), 0.005))
    z_plane = plot_pole_zero_maps(z).axes[0]
    assert (z_plane.get_xlabel(), z_plane.get_ylabel()) == ("Re z", "Im z")


# --- the stability map ------------------------------------------------------------------

@pytest.fixture(scope="module")
def small_map(preset):
    spec = MapSpec("popov", {"K": [5.0, 40.0], "k": [5.0, 3000.0]}, {"duration": 1.0}, model=preset)
    return run_map(spec, executor="serial")


def test_stability_map_is_a_colour_map_with_colour_bars(small_map):
    fig = plot_map(small_map)
    fig.canvas.draw()
    panels = [ax for ax in fig.axes if not hasattr(ax, "_colorbar")]
    meshes = [m for ax in panels for m in ax.collections if m.get_array() is not None]
    assert len(meshes) == 2
    for mesh in meshes:
        assert mesh.colorbar is not None                    # a colour bar names the outcomes
        bar_ticks = [t.get_text() for t in mesh.colorbar.ax.get_xticklabels()
                     + mesh.colorbar.ax.get_yticklabels() if t.get_text()]
        assert "certified" in bar_ticks or "settled" in bar_ticks
        cmap = mesh.get_cmap()
        rgb = np.array([to_rgb(cmap(i)) for i in range(cmap.N)])
        assert np.ptp(rgb, axis=1).max() > 0.2              # colours, not shades of gray
    assert _outside(fig) == []


# --- the runtime study's protective stop ------------------------------------------------

def test_runtime_stop_figure_calls_the_simulated_sensor_simulated(preset, screen):
    from forcekit.control import ImpedanceController
    from forcekit.report._study_figures import plot_protective_stop
    from forcekit.runtime import SafetyLimits, SimulatedJoint, run_loop

    law = ImpedanceController(K=5, D=1, Kc=0.02, Ti=2.0, torque_limit=0.6)
    rep = run_loop(law, SimulatedJoint(preset, contact=screen, surface=7.0), duration=1.0,
                   reference=10.0, clock="simulated", limits=SafetyLimits(force=1.0))
    fig = plot_protective_stop(rep, force_limit=1.0)
    texts = _legend_and_title_texts(fig)
    assert any("force" in t for t in texts)
    assert [t for t in texts if re.search(r"\bmeasured\b", t, re.I)] == []
    assert _outside(fig) == []
