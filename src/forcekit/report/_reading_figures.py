"""Two readings side by side: the same panels over time, one column per reading.

The thesis-fidelity studies (``reading-force-gain``, ``reading-fig6.9``) show
today's runs beside the runs of a hypothesis; each column is one reading, its
rows the panels of :data:`forcekit.studies.PANELS`, the rows sharing their
y axis so the columns compare at a glance.  Values read off the thesis'
figures are drawn as dotted gray lines (``marks``).

References
----------
Henriksson 2000, Figs 6.4-6.9; Appendix C, Figs C.4, C.8.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

from .._core.errors import ParameterError
from ..studies import PANELS
from ._figures import _GRID, LINE_STYLES, _inner_reference, _is_force_law

__all__ = ["plot_readings"]

# levels read off the thesis' figures: gray, each its own dash
_MARK_GRAYS = ("0.45", "0.65")
_MARK_STYLES = (":", (0, (4, 2)), (0, (1, 3)))


def plot_readings(columns: Sequence[tuple[str, Sequence[Any]]], panels: Sequence[str],
                  title: str | None = None, marks: Mapping[str, Sequence[tuple[float, str]]] | None = None,
                  plot_until: float | None = None):
    """Columns of stacked panels, one column per reading of the thesis.

    Parameters
    ----------
    columns : sequence of (str, sequence of RunOutcome)
        Each column's heading and its runs (``label``, ``params``, ``result``,
        and ``controller`` for the replayed panels).
    panels : sequence of str
        Names from :data:`PANELS`, one row each.
    title : str, optional
        Title over the figure.
    marks : mapping, optional
        Panel name -> ``(value, label)`` pairs: levels read off the thesis'
        figures, drawn in every column.
    plot_until : float, optional
        End of the time axis (s); default the longest run.

    Returns
    -------
    matplotlib.figure.Figure

    Raises
    ------
    ParameterError
        If a column has no runs or a panel is not one of :data:`PANELS`.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    columns = tuple((str(heading), tuple(runs)) for heading, runs in columns)
    panels = tuple(panels)
    marks = dict(marks or {})
    empty = [heading for heading, runs in columns if not runs]
    if not columns or empty:
        raise ParameterError(f"columns = {[h for h, _ in columns]!r}: expected at least one column, "
                             f"each with runs (empty: {empty!r})")
    unknown = [p for p in (*panels, *marks) if p not in PANELS]
    if unknown or not panels:
        raise ParameterError(f"panels = {panels!r}, marks on {tuple(marks)!r}: expected names from "
                             f"{', '.join(PANELS)}")
    t_end = plot_until if plot_until is not None else max(
        float(r.result.t[-1]) for _, runs in columns for r in runs)

    fig = Figure(figsize=(5.2 * len(columns), 1.9 * len(panels) + 1.1), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(len(panels), len(columns), sharex=True, sharey="row", squeeze=False)
    replayed: dict[int, Any] = {}
    for j, (heading, runs) in enumerate(columns):
        for i, panel in enumerate(panels):
            ax = axes[i, j]
            ylabel, signal = PANELS[panel]
            for k, run in enumerate(runs):
                r = run.result
                shown = r.t <= t_end * (1 + 1e-12)
                values = signal(r)
                if panel == "position_reference":
                    inner = _inner_reference(run, replayed)
                    values = inner if inner is not None else values
                style = LINE_STYLES[k % len(LINE_STYLES)]
                ax.plot(r.t[shown], values[shown], color="black", linewidth=1.0, linestyle=style,
                        label=run.label)
                if panel == "force" and _is_force_law(run):
                    ax.plot(r.t[shown], r.reference[shown], color="0.45", linewidth=0.8, linestyle=":",
                            label="force reference")
            for m, (value, label) in enumerate(marks.get(panel, ())):
                ax.axhline(value, color=_MARK_GRAYS[m % len(_MARK_GRAYS)], linewidth=1.0,
                           linestyle=_MARK_STYLES[m % len(_MARK_STYLES)], label=label)
            if j == 0:
                ax.set_ylabel(ylabel)
            ax.grid(True, **_GRID)
        axes[0, j].set_title(heading, fontsize="medium")
        axes[-1, j].set_xlabel("time (sec)")
        axes[-1, j].set_xlim(0.0, t_end)
        _legends(axes[:, j])
    if title:
        fig.suptitle(title, fontsize="medium")
    return fig


def _legends(axes) -> None:
    """Each entry once per column, on the panel where it first appears (runs on the top one)."""
    seen: set[str] = set()
    for ax in axes:
        handles, labels = [], []
        for h, lab in zip(*ax.get_legend_handles_labels()):
            if lab not in seen:
                seen.add(lab)
                handles.append(h)
                labels.append(lab)
        if handles:
            ax.legend(handles, labels, fontsize="small", frameon=False, loc="best")
