"""Draw a study's figure from its specification: the one place a figure kind meets its drawer.

A study's outcome lists :class:`~forcekit.studies.FigureSpec` values (stem, kind,
data); :func:`draw_figure` looks the kind up in :data:`FIGURE_KINDS` and calls
that drawer with the spec's data as keywords.  The drawers' modules (and
matplotlib) load on the first figure drawn.
"""

from __future__ import annotations

import importlib
from typing import Any

from .._core.errors import ParameterError

__all__ = ["FIGURE_KINDS", "draw_figure", "plot_popov_result"]

#: figure kind -> (module of forcekit.report, drawer): what ``FigureSpec.kind`` may name
FIGURE_KINDS: dict[str, tuple[str, str]] = {
    "runs": ("._figures", "plot_runs"),
    "velocity-estimates": ("._velocity_figures", "plot_velocity_estimates"),
    "velocity-sensitivity": ("._velocity_figures", "plot_sensitivity"),
    "ch4-validation": ("._chapter4_figures", "plot_validation"),
    "ch4-step": ("._chapter4_figures", "plot_step_response"),
    "ch4-prbs": ("._chapter4_figures", "plot_prbs"),
    "ch4-bode": ("._chapter4_figures", "plot_bode"),
    "ch4-pzmap": ("._chapter4_figures", "plot_pole_zero"),
    "pwa-cells": ("._study_figures", "plot_cells"),
    "popov": ("._draw", "plot_popov_result"),
    "stability-map": ("._study_figures", "plot_map"),
    "safe-gains": ("._safe_gain_figures", "plot_safe_gains"),
    "friction": ("._study_figures", "plot_friction"),
    "multibody": ("._study_figures", "plot_multibody"),
    "protective-stop": ("._study_figures", "plot_protective_stop"),
    "emps": ("._study_figures", "plot_emps"),
    "robot-arm": ("._study_figures", "plot_robot_arm"),
    "passivity": ("._passivity_figures", "plot_admittance"),
    "readings": ("._reading_figures", "plot_readings"),
    "sampled-k-ranges": ("._sampled_figures", "plot_k_ranges"),
    "resolver": ("._chapter7_figures", "plot_resolver"),
    "friction-identified": ("._chapter7_figures", "plot_friction_identified"),
    # the circle on the tilted whiteboard (circle-* studies)
    "circle": ("._circle_figures", "plot_circle"),
}


def plot_popov_result(result: Any):
    """The Popov plot of an analysis result (Fig 6.2), by :func:`forcekit.analysis.plot_popov`."""
    from ..analysis import plot_popov

    return plot_popov(result)


def draw_figure(spec: Any):
    """The :class:`matplotlib.figure.Figure` of one figure specification.

    Parameters
    ----------
    spec : FigureSpec
        A figure of a study's outcome (``outcome.figures``): its ``kind`` names
        the drawer, its ``data`` are the drawer's keywords.

    Returns
    -------
    matplotlib.figure.Figure

    Raises
    ------
    ParameterError
        If ``spec.kind`` is not one of :data:`FIGURE_KINDS`.
    """
    kind = getattr(spec, "kind", None)
    if kind not in FIGURE_KINDS:
        raise ParameterError(f"figure kind {kind!r} (figure {getattr(spec, 'stem', spec)!r}): "
                             f"expected one of {', '.join(FIGURE_KINDS)}")
    module, name = FIGURE_KINDS[kind]
    drawer = getattr(importlib.import_module(module, __package__), name)
    return drawer(**spec.data)
