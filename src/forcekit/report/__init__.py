"""Figures in the thesis' style and the reproduction report (PNG, JSON, HTML).

The names below load on first use (PEP 562).  The report draws and writes what
the studies (:mod:`forcekit.studies`) compute: a study's outcome lists its
figures as :class:`~forcekit.studies.FigureSpec` values (stem, kind, data) and
:func:`draw_figure` draws one; :func:`figure_png` renders it.
"""

from __future__ import annotations

from .._core.lazy import lazy_attributes

# name -> the submodule that defines it
_LAZY = {
    "PANELS": "._figures", "figure_png": "._figures", "plot_runs": "._figures", "save_figure": "._figures",
    "render_index": "._html",
    "breakdown": "._check_text", "natural_form": "._check_text", "status_label": "._check_text",
    "tally": "._check_text", "verdict": "._check_text",
    "FIGURE_KINDS": "._draw", "draw_figure": "._draw",
    "plot_velocity_estimates": "._velocity_figures", "plot_sensitivity": "._velocity_figures",
    "plot_cells": "._study_figures", "plot_map": "._study_figures",
    "ReproduceSummary": "._reproduce", "check_record": "._reproduce", "jsonable": "._reproduce",
    "reproduce": "._reproduce", "run_record": "._reproduce",
}

__all__ = [
    "draw_figure",
    "FIGURE_KINDS",
    "plot_runs",
    "figure_png",
    "save_figure",
    "PANELS",
    "plot_velocity_estimates",
    "plot_sensitivity",
    "plot_cells",
    "plot_map",
    "reproduce",
    "ReproduceSummary",
    "render_index",
    "check_record",
    "run_record",
    "jsonable",
    "tally",
    "breakdown",
    "verdict",
    "natural_form",
    "status_label",
]


__getattr__, __dir__ = lazy_attributes(__name__, _LAZY, globals())
