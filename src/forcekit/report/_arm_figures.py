"""Figures of the three-joint arm studies: the hold, the push test, Fig 5.4 on one axis, observers.

Each drawer takes a study's :class:`~forcekit.studies.FigureSpec` data as keywords
and returns a :class:`matplotlib.figure.Figure` (Agg canvas, no pyplot).

References
----------
Henriksson 2000, Fig 5.4 (position and force against time), Fig 6.3 (observer velocity).
"""

from __future__ import annotations

import numpy as np

__all__ = ["plot_arm_gravity_hold", "plot_arm_push", "plot_arm_one_axis", "plot_arm_observers"]

_STYLES = ("-", "--", "-.", ":")
_GRID = dict(color="0.88", linewidth=0.5)


def _figure(size):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=size, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def plot_arm_gravity_hold(holds, fall, bound_m: float):
    """Tool drift (mm) with gravity compensation from each pose, and the fall without it."""
    fig = _figure((9.0, 3.8))
    ax_hold, ax_fall = fig.subplots(1, 2)
    for (label, t, drift), ls in zip(holds, _STYLES):
        ax_hold.plot(t, 1e3 * np.asarray(drift), color="black", linestyle=ls, linewidth=1.0, label=label)
    ax_hold.axhline(1e3 * bound_m, color="0.6", linestyle="--", linewidth=0.8, label="1 mm bound")
    ax_hold.set_yscale("symlog", linthresh=1e-3)
    ax_hold.set_ylabel("Tool drift (mm)")
    ax_hold.set_title("K = D = 0, gravity compensated", fontsize="medium")
    t, drift = fall
    ax_fall.plot(t, 1e3 * np.asarray(drift), color="black", linewidth=1.0)
    ax_fall.set_ylabel("Tool drift (mm)")
    ax_fall.set_title("pose 0 without gravity compensation", fontsize="medium")
    for ax in (ax_hold, ax_fall):
        ax.set_xlabel("time (sec)")
        ax.grid(True, **_GRID)
    ax_hold.legend(frameon=False, fontsize="small")
    return fig


def plot_arm_push(t, tool, push, windows, K, measured, title: str = "", damping=()):
    """Tool displacement and the applied push per axis; measured against commanded stiffness.

    ``damping``: per axis (D fitted to the release, D commanded),
    N s/m, written under the bars.
    """
    fig = _figure((9.5, 5.2))
    grid = fig.add_gridspec(2, 2, width_ratios=(2.2, 1.0))
    ax_x = fig.add_subplot(grid[0, 0])
    ax_f = fig.add_subplot(grid[1, 0], sharex=ax_x)
    ax_k = fig.add_subplot(grid[:, 1])
    tool, push = 1e3 * np.asarray(tool), np.asarray(push)
    for a, (axis, ls) in enumerate(zip("xyz", _STYLES)):
        ax_x.plot(t, tool[:, a], color="black", linestyle=ls, linewidth=1.0, label=axis)
        ax_f.step(t, push[:, a], where="post", color="black", linestyle=ls, linewidth=1.0, label=axis)
    for half_end, full_end, release_end in windows:
        for edge in (half_end, full_end):
            ax_x.axvline(edge, color="0.75", linewidth=0.6)
    ax_x.set_ylabel("Tool - reference (mm)")
    ax_f.set_ylabel("Push (N)")
    ax_f.set_xlabel("time (sec)")
    ax_x.set_title(f"Push and release, {title}", fontsize="medium")
    ax_x.legend(frameon=False, fontsize="small", ncol=3)
    pos = np.arange(3)
    ax_k.bar(pos - 0.18, K, width=0.36, color="0.75", label="commanded")
    ax_k.bar(pos + 0.18, measured, width=0.36, color="black", label="measured (dF/dx)")
    ax_k.set_xticks(pos, list("xyz"))
    ax_k.set_ylabel("Stiffness (N/m)")
    ax_k.legend(frameon=False, fontsize="small", loc="upper left")
    if damping:
        ax_k.set_xlabel("release D (N s/m), fitted / commanded:\n"
                        + ", ".join(f"{ax} {dm:.0f}/{de:.0f}" for ax, (dm, de) in zip("xyz", damping)),
                        fontsize="small")
    for ax in (ax_x, ax_f, ax_k):
        ax.grid(True, **_GRID)
    return fig


def plot_arm_one_axis(runs, xc: float, r_m: float):
    """Fig 5.4 on one axis: travel along the normal (r-units) and force, with (5.5)-(5.6) dotted."""
    fig = _figure((6.4, 4.9))
    ax_x, ax_f = fig.subplots(2, 1, sharex=True)
    t_end = max(float(run[1][-1]) for run in runs)
    ax_x.axhline(xc, color="0.6", linewidth=0.7, label="board surface xc")
    for (label, t, x, force, x_inf, F_inf), ls in zip(runs, _STYLES):
        ax_x.plot(t, x, color="black", linestyle=ls, linewidth=1.0, label=label)
        ax_f.plot(t, force, color="black", linestyle=ls, linewidth=1.0, label=label)
        ax_x.axhline(x_inf, color="0.45", linestyle=":", linewidth=0.8)
        ax_f.axhline(F_inf, color="0.45", linestyle=":", linewidth=0.8)
    # the impact as the pen meets the board is a short spike: the axis shows the equilibria
    peak = max(float(np.max(run[3])) for run in runs)
    top = 1.6 * max(run[5] for run in runs)
    if peak > top:
        ax_f.set_ylim(-0.05 * top, top)
        ax_f.set_title(f"impact peaks up to {peak:.0f} N are cut off", fontsize="small")
    ax_x.set_ylabel(f"Position (r = {100 * r_m:g} cm)")
    ax_f.set_ylabel("Force (N)")
    ax_f.set_xlabel("time (sec)")
    ax_f.set_xlim(0.0, t_end)
    ax_x.set_title("Fig 5.4 along the board's normal; dotted: (5.5)-(5.6)", fontsize="medium")
    ax_x.legend(frameon=False, fontsize="small", loc="lower right")
    for ax in (ax_x, ax_f):
        ax.grid(True, **_GRID)
    return fig


def plot_arm_observers(runs, flexible=None):
    """Joint 1's true velocity and each source's estimate during the push test; RMS errors."""
    rows = 1 + (flexible is not None)
    fig = _figure((9.5, 3.0 * rows + 0.6))
    grid = fig.add_gridspec(rows, 2, width_ratios=(2.2, 1.0))
    ax_w = fig.add_subplot(grid[0, 0])
    ax_e = fig.add_subplot(grid[:, 1])
    t0, tv = runs[0][1], np.asarray(runs[0][2])
    ax_w.plot(t0, tv[:, 0], color="0.6", linewidth=2.4, label="true")
    for (source, t, _, est, _), ls in zip(runs, _STYLES):
        if source != "true":
            ax_w.plot(t, np.asarray(est)[:, 0], color="black", linestyle=ls, linewidth=1.0, label=source)
    ax_w.set_ylabel("Joint 1 velocity (rad/sec)")
    ax_w.set_title("Push test: joint-velocity estimates", fontsize="medium")
    ax_w.legend(frameon=False, fontsize="small", ncol=3)
    names = [r[0] for r in runs] + (["flexible, observer"] if flexible is not None else [])
    errors = [r[4] for r in runs] + ([flexible[3]] if flexible is not None else [])
    ax_e.bar(np.arange(len(names)), errors, color="black")
    ax_e.set_xticks(np.arange(len(names)), names, rotation=30, ha="right", fontsize="small")
    ax_e.set_ylabel("RMS velocity error (rad/sec)")
    axes = [ax_w, ax_e]
    if flexible is not None:
        t, true, est, _ = flexible
        ax_flex = fig.add_subplot(grid[1, 0], sharex=ax_w)
        ax_flex.plot(t, np.asarray(true)[:, 0], color="0.6", linewidth=2.4, label="true (motor side)")
        ax_flex.plot(t, np.asarray(est)[:, 0], color="black", linewidth=1.0, label="observer (rigid model)")
        ax_flex.set_ylabel("Joint 1 velocity (rad/sec)")
        ax_flex.set_title("flexible joints (4.7)", fontsize="medium")
        ax_flex.legend(frameon=False, fontsize="small")
        axes.append(ax_flex)
    axes[-1 if flexible is not None else 0].set_xlabel("time (sec)")
    for ax in axes:
        ax.grid(True, **_GRID)
    return fig
