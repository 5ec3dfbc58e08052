"""Figures in the style of the thesis: stacked black-line panels over time.

Figures are built on matplotlib's Agg canvas directly (no pyplot, no screen, no
global state), so they can be drawn from any thread or a headless server.  The
panels' names, labels and signals are the scenario schema's
(:data:`forcekit.studies.PANELS`); a scenario's outcome asks for this figure
with a ``FigureSpec`` of kind ``"runs"``.

References
----------
Henriksson 2000, Figs 5.4-5.6 (position, velocity and force against time),
Figs 6.3-6.9 (control signal, observer velocity, position reference).
"""

from __future__ import annotations

import io
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from .._core.errors import ParameterError
from .._core.io import atomic_write_bytes
from ..studies import PANELS   # the panels' vocabulary is the scenario schema's

__all__ = ["PANELS", "plot_runs", "figure_png", "save_figure"]

# solid, dashed, dash-dot, then denser patterns; dotted is kept for references
LINE_STYLES = ("-", "--", "-.", (0, (6, 2, 1, 2, 1, 2)), (0, (10, 3)), (0, (3, 1, 3, 4)))
_GRID = dict(color="0.88", linewidth=0.5)


def _is_force_law(run: Any) -> bool:
    meta = getattr(run.result, "meta", {}) or {}
    return meta.get("reference_unit") == "N" or run.params.get("type") == "direct-force"


def plot_runs(runs: Any, panels: Sequence[str] = ("position", "velocity", "force"),
              title: str | None = None, plot_until: float | None = None):
    """Stacked panels of several runs sharing the time axis, as the thesis draws them.

    Parameters
    ----------
    runs : ScenarioOutcome or sequence of RunOutcome
        The runs to draw (anything with ``label``, ``params`` and ``result``).
        An outcome also gives the default title.
    panels : sequence of str
        Names from :data:`PANELS`: ``"position"`` (arm position x3, with the
        surface position xc in thin gray), ``"velocity"`` (motor velocity x2),
        ``"force"`` (true contact force, with a force law's reference dotted),
        ``"control"`` (torque command u), ``"velocity_estimate"`` (motor velocity
        with the observer's estimate in gray), ``"position_reference"`` (the inner
        loop's position reference of direct force control), ...  The last two
        replay the run's ``controller`` (a RunOutcome carries it).
    title : str, optional
        Title over the top panel.
    plot_until : float, optional
        End of the time axis (s); default the longest run.

    Returns
    -------
    matplotlib.figure.Figure
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    if hasattr(runs, "runs"):
        title = title if title is not None else getattr(runs, "title", None)
        runs = runs.runs
    runs = tuple(runs)
    panels = tuple(panels)
    if not runs:
        raise ParameterError("runs = (): expected at least one run to plot")
    unknown = [p for p in panels if p not in PANELS]
    if unknown or not panels:
        raise ParameterError(f"panels = {panels!r}: expected names from {', '.join(PANELS)}")
    t_end = plot_until if plot_until is not None else max(float(r.result.t[-1]) for r in runs)

    fig = Figure(figsize=(6.4, 1.9 * len(panels) + 0.9), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(len(panels), 1, sharex=True, squeeze=False)[:, 0]
    replayed: dict[int, Any] = {}
    for ax, panel in zip(axes, panels):
        ylabel, signal = PANELS[panel]
        if panel == "position":
            _draw_surfaces(ax, runs, t_end)
        for i, run in enumerate(runs):
            r = run.result
            shown = r.t <= t_end * (1 + 1e-12)
            style = LINE_STYLES[i % len(LINE_STYLES)]
            values = signal(r)
            if panel == "position_reference":
                inner = _inner_reference(run, replayed)
                values = inner if inner is not None else values
            ax.plot(r.t[shown], values[shown], color="black", linewidth=1.0,
                    linestyle=style, label=run.label)
            if panel == "velocity_estimate":
                estimate = _velocity_estimate(run, replayed)
                if estimate is not None:
                    name = "observer estimate" if len(runs) == 1 else f"{run.label}: observer estimate"
                    # a broad gray line under the black one: visible where they differ
                    ax.plot(r.t[shown], estimate[shown], color="0.6", linewidth=2.4,
                            linestyle=style, label=name, zorder=1.5)
            if panel == "force" and _is_force_law(run):
                ax.plot(r.t[shown], r.reference[shown], color="black", linewidth=0.8,
                        linestyle=":", label=f"{run.label}: force reference")
        ax.set_ylabel(ylabel)
        ax.grid(True, **_GRID)
    axes[-1].set_xlabel("time (sec)")
    axes[-1].set_xlim(0.0, t_end)
    if title:
        axes[0].set_title(title, fontsize="medium")
    _legend(axes)
    return fig


def _states(run: Any, cache: dict[int, Any]) -> np.ndarray | None:
    """The controller states of a run, replayed from its measurements (None if unknown)."""
    controller = getattr(run, "controller", None)
    if controller is None:
        return None
    if id(run) not in cache:
        from ..simulation import replay
        cache[id(run)] = replay(controller, run.result)[0]
    return cache[id(run)]


def _padded(values: np.ndarray, n: int) -> np.ndarray:
    out = np.full(n, np.nan)
    out[:values.size] = values
    return out


def _velocity_estimate(run: Any, cache: dict[int, Any]) -> np.ndarray | None:
    """The observer's estimate of the motor velocity at each sample (observer-based laws)."""
    controller = getattr(run, "controller", None)
    if not getattr(controller, "has_observer", False):
        return None
    states = _states(run, cache)
    return _padded(controller.state_view(states).velocity_estimate, run.result.t.size)


def _inner_reference(run: Any, cache: dict[int, Any]) -> np.ndarray | None:
    """The position reference r the force loop gives the inner loop (direct force control)."""
    controller = getattr(run, "controller", None)
    fields = getattr(controller, "state_fields", ())
    if not any(f.name == "position_reference" for f in fields):
        return None
    states = _states(run, cache)
    return _padded(controller.state_view(states).position_reference, run.result.t.size)


def _draw_surfaces(ax, runs: tuple, t_end: float) -> None:
    drawn: list[np.ndarray] = []
    for run in runs:
        r = run.result
        xc = np.asarray(r.surface, float)
        if not np.any(np.isfinite(xc)) or any(d.shape == xc.shape and np.array_equal(d, xc) for d in drawn):
            continue
        shown = r.t <= t_end * (1 + 1e-12)
        ax.plot(r.t[shown], xc[shown], color="0.6", linewidth=0.7,
                label="surface xc" if not drawn else None)
        drawn.append(xc)


def _legend(axes) -> None:
    handles, labels = [], []
    for ax in axes:
        for h, lab in zip(*ax.get_legend_handles_labels()):
            if lab not in labels:
                handles.append(h)
                labels.append(lab)
    if handles:
        axes[0].legend(handles, labels, fontsize="small", frameon=False,
                       ncol=min(3, len(labels)), loc="best")


def figure_png(fig, dpi: int = 120) -> bytes:
    """The figure rendered as PNG bytes, cropped to its drawn artists (nothing clipped)."""
    buffer = io.BytesIO()
    # bbox_inches="tight" grows the canvas to any label a fixed layout left outside it
    fig.savefig(buffer, format="png", dpi=dpi, bbox_inches="tight", pad_inches=0.05)
    return buffer.getvalue()


def save_figure(fig, path: str | Path, dpi: int = 120) -> Path:
    """Write the figure as a PNG file, atomically."""
    return atomic_write_bytes(path, figure_png(fig, dpi=dpi))

