"""Figures in the thesis' style and the reproduction report (PNG, JSON, HTML)."""

from ._figures import PANELS, figure_png, plot_runs, save_figure
from ._html import render_index
from ._reproduce import ReproduceSummary, check_record, jsonable, reproduce, run_record
from . import _velocity_study  # noqa: F401  (registers the 'velocity-estimation' scenario)
from . import _chapter4  # noqa: F401  (registers the 'ch4' scenario)
from . import _stability  # noqa: F401  (registers 'stability-5.4' and 'popov-fig6.2')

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
from . import _measured_data  # noqa: F401  (registers the 'measured-data' scenario)
from . import _runtime_study  # noqa: F401  (registers the 'runtime-loop' scenario)
from . import _multibody_study  # noqa: F401  (registers the 'multibody-2d' scenario)
from . import _friction_study  # noqa: F401  (registers the 'friction-7.2' scenario)
