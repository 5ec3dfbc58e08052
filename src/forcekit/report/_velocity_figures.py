"""Figures of the velocity-estimation study, in the style of the thesis' Figs 5.5 and 6.3.

:func:`plot_velocity_estimates` draws one run's velocity estimates over the
true velocity and their errors; :func:`plot_sensitivity` the RMS error ratios
of the sensitivity cases.  Both return a :class:`matplotlib.figure.Figure`
drawn off-screen (Agg).

References
----------
Henriksson 2000, Fig 5.5 (differentiated and low-pass filtered velocity) and
Fig 6.3 (observer-based impedance control in contact).
"""

from __future__ import annotations

import math
import textwrap
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from ..simulation import SimulationResult
    from ..studies import VelocityEstimates

__all__ = ["plot_velocity_estimates", "plot_sensitivity"]

_GRID = dict(color="0.88", linewidth=0.5)


def _figure(height: float):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(6.4, height), layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def plot_velocity_estimates(est: VelocityEstimates, result: SimulationResult | None = None,
                            required_ratio: float | None = None):
    """Arm position, the velocity estimates against the truth, and their errors.

    Black lines on white as the thesis' Figs 5.5 and 6.3: the filtered
    derivative (as Fig 5.5), then both observers (as Fig 6.3), each over the
    true velocity (gray), then the three errors with their RMS values.

    Returns
    -------
    matplotlib.figure.Figure
    """
    panels = 4 if result is not None else 3
    fig = _figure(1.9 * panels + 0.9)
    axes = list(fig.subplots(panels, 1, sharex=True))
    if result is not None:
        ax = axes.pop(0)
        ax.plot(result.t, result.surface, color="0.6", linewidth=0.7, label="surface xc")
        ax.plot(result.t, result.x[:, 2], color="black", linewidth=1.0, label="arm position")
        ax.set_ylabel("Position (rad)")
        ax.legend(fontsize="small", frameon=False, loc="lower right")
        ax.grid(True, **_GRID)
        ax.set_title("Velocity estimates with resolver ripple, quantisation and noise",
                     fontsize="medium")
    ax = axes[0]
    ax.plot(est.t, est.true, color="0.6", linewidth=2.2, label="true velocity")
    ax.plot(est.t, est.derivative, color="black", linewidth=0.8,
            label=f"differentiated, low-pass filtered ({est.derivative_method}; as Fig 5.5)")
    ax = axes[1]
    ax.plot(est.t, est.true, color="0.6", linewidth=2.2, label="true velocity")
    ax.plot(est.t, est.thesis_observer, color="black", linewidth=0.9, linestyle="--",
            label="thesis' observer, no force input (as Fig 6.3)")
    ax.plot(est.t, est.observer, color="black", linewidth=0.8,
            label="forcekit observer, force input")
    for ax in axes[:2]:
        ax.set_ylabel("Velocity (rad/sec)")
        ax.legend(fontsize="small", frameon=False, loc="upper right")
        ax.grid(True, **_GRID)
    ax = axes[2]
    ax.plot(est.t, est.derivative_error, color="0.55", linewidth=0.8,
            label=f"differentiated: RMS {est.rms_derivative:.3g} rad/s")
    ax.plot(est.t, est.thesis_observer_error, color="black", linewidth=0.9, linestyle="--",
            label=f"thesis' observer: RMS {est.rms_thesis_observer:.3g} rad/s "
                  f"(ratio {est.thesis_ratio:.3g})")
    ax.plot(est.t, est.observer_error, color="black", linewidth=1.0,
            label=f"forcekit observer: RMS {est.rms_observer:.3g} rad/s (ratio {est.ratio:.3g})")
    ax.axhline(0.0, color="0.6", linewidth=0.5)
    ax.set_ylabel("Error (rad/sec)")
    title = "ratio: RMS differentiated / RMS observer"
    if required_ratio is not None:
        title += f"; required >= {required_ratio:g} (forcekit)"
    ax.legend(fontsize="small", frameon=False, loc="lower right", title=title,
              title_fontsize="small")
    ax.grid(True, **_GRID)
    ax.set_xlabel("time (sec)")
    ax.set_xlim(float(est.t[0]), float(est.t[-1]))
    return fig


def plot_sensitivity(cases, required_ratio: float | None = None):
    """The ratio rms_derivative / rms_observer of each case, for both observers.

    The ratio axis is logarithmic: the forcekit observer's and the thesis'
    observer's ratios lie on either side of 1 (right of it the observer is the
    better estimate).

    Returns
    -------
    matplotlib.figure.Figure
    """
    cases = tuple(cases)
    # long case labels wrapped so that they fit beside the axes (constrained layout
    # cannot shrink the axes below the width of its tick labels)
    labels = [textwrap.fill(c.label, 28) for c in cases]
    lines = sum(lab.count("\n") + 1 for lab in labels)
    fig = _figure(0.3 * lines + 2.1)
    ax = fig.subplots()
    y = np.arange(len(cases))[::-1].astype(float)
    # the forcekit observer's values above their markers, the thesis' below: equal
    # ratios (lever arm 0) do not print over each other
    for attr, style, label, above in (
            ("ratio", dict(marker="o", color="black", markersize=5),
             "forcekit observer (force input)", True),
            ("thesis_ratio", dict(marker="s", markerfacecolor="white", markeredgecolor="black",
                                  markersize=5), "thesis' observer", False)):
        r = np.array([getattr(c, attr) for c in cases])
        ax.plot(r, y, linestyle="none", label=label, **style)
        for yi, ri in zip(y, r):
            ax.annotate(f"{ri:.3g}", (ri, yi), xytext=(0, 5 if above else -5),
                        textcoords="offset points", ha="center",
                        va="bottom" if above else "top", fontsize="x-small")
    if required_ratio is not None:
        ax.axvline(required_ratio, color="black", linestyle="--", linewidth=0.8,
                   label=f"required {required_ratio:g} (forcekit observer)")
    ax.axvline(1.0, color="0.5", linewidth=0.6)
    ax.set_xscale("log")
    values = [x for c in cases for x in (c.ratio, c.thesis_ratio) if x > 0 and math.isfinite(x)]
    ax.set_xlim(0.5 * min([*values, 1.0]), 2.0 * max([*values, required_ratio or 1.0]))
    ax.set_ylim(-0.7, len(cases) - 0.3)
    ax.set_yticks(y, labels, fontsize="small")
    ax.set_xlabel("RMS error ratio, differentiated / observer")
    ax.grid(True, **_GRID)
    ax.set_title("Sensitivity of the velocity-error ratios", fontsize="medium")
    fig.legend(fontsize="small", frameon=False, loc="outside lower center", ncol=2)
    return fig
