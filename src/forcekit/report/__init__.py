"""Figures in the thesis' style and the reproduction report (PNG, JSON, HTML).

The names below load on first use (PEP 562).  The report draws and writes what
the studies (:mod:`forcekit.studies`) compute.
"""

from __future__ import annotations

from .._core.lazy import lazy_attributes

# name -> the submodule that defines it
_LAZY = {
    "PANELS": "._figures", "figure_png": "._figures", "plot_runs": "._figures", "save_figure": "._figures",
    "render_index": "._html",
    "ReproduceSummary": "._reproduce", "check_record": "._reproduce", "jsonable": "._reproduce",
    "reproduce": "._reproduce", "run_record": "._reproduce",
}

__all__ = [
    "plot_runs",
    "figure_png",
    "save_figure",
    "PANELS",
    "reproduce",
    "ReproduceSummary",
    "render_index",
    "check_record",
    "run_record",
    "jsonable",
]


__getattr__, __dir__ = lazy_attributes(__name__, _LAZY, globals())
