"""Figures of wrench sensing: the raw and the compensated wrench along the tool's sweep.

:func:`plot_tool_gravity` draws what the study ``arm-tool-gravity`` computed:
the joint angles of the sweep, the raw sensor force (the tool's weight turning
in the sensor frame, plus the bias), and the magnitudes of the compensated
force and torque on a log scale with the done-when limits, noise-free and
noisy, the rest windows shaded.  Returns a :class:`matplotlib.figure.Figure`
drawn off-screen (Agg).

References
----------
Kubus, Kroger & Wahl, IEEE/RSJ IROS 2008 (the load model compensated).
"""

from __future__ import annotations

import numpy as np

__all__ = ["plot_tool_gravity"]


def _shade(ax, t, rest) -> None:
    """Shade the spans where ``rest`` is true."""
    edges = np.flatnonzero(np.diff(np.r_[0, rest.astype(int), 0]))
    for a, b in zip(edges[::2], edges[1::2]):
        ax.axvspan(t[a], t[b - 1], color="0.92", linewidth=0)


def plot_tool_gravity(t, raw, compensated, rest, q, force_limit_N: float, torque_limit_Nm: float,
                      noisy=None):
    """Joint angles, raw sensor force, and |f|, |tau| of the compensated wrench along the sweep.

    Parameters
    ----------
    t : array (N,)
        Time (s).
    raw : array (N, 6)
        The raw sensor wrench (sensor frame).
    compensated : array (N, 6)
        The processed wrench (base frame, tool site), noise-free sensor.
    rest : array (N,) of bool
        The rest windows where the done-when is evaluated.
    q : array (N, n)
        Joint angles (rad).
    force_limit_N, torque_limit_Nm : float
        The limits drawn.
    noisy : array (N, 6), optional
        The processed wrench of the noisy run (gray).

    Returns
    -------
    matplotlib.figure.Figure
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    t, raw, comp = np.asarray(t), np.asarray(raw), np.asarray(compensated)
    rest, q = np.asarray(rest, dtype=bool), np.asarray(q)
    fig = Figure(figsize=(7.0, 8.2), layout="constrained")
    FigureCanvasAgg(fig)
    ax_q, ax_raw, ax_f, ax_t = fig.subplots(4, 1, sharex=True)
    for ax in (ax_q, ax_raw, ax_f, ax_t):
        _shade(ax, t, rest)
        ax.grid(color="0.88", linewidth=0.5)
    for j in range(q.shape[1]):
        ax_q.plot(t, q[:, j], linewidth=1.0, label=f"joint {j + 1}")
    ax_q.set_ylabel("Joint angle (rad)")
    ax_q.legend(fontsize="small", frameon=False, ncol=q.shape[1], loc="upper left")
    for i, name in enumerate(("Fx", "Fy", "Fz")):
        ax_raw.plot(t, raw[:, i], linewidth=1.0, label=name)
    ax_raw.set_ylabel("Raw force (N)\nsensor frame")
    ax_raw.legend(fontsize="small", frameon=False, ncol=3, loc="upper left")
    tiny = 1e-12
    for ax, part, limit, unit in ((ax_f, slice(0, 3), force_limit_N, "N"),
                                  (ax_t, slice(3, 6), torque_limit_Nm, "N m")):
        if noisy is not None:
            ax.semilogy(t, np.linalg.norm(np.asarray(noisy)[:, part], axis=1) + tiny, color="0.65",
                        linewidth=0.6, label="noisy sensor, low-passed")
        ax.semilogy(t, np.linalg.norm(comp[:, part], axis=1) + tiny, color="black", linewidth=1.0,
                    label="noise-free sensor")
        ax.axhline(limit, color="tab:red", linewidth=0.9, linestyle="--", label=f"{limit:g} {unit}")
        ax.set_ylabel(f"Compensated |{'f' if unit == 'N' else 'tau'}| ({unit})")
        ax.legend(fontsize="small", frameon=False, loc="lower right")
    ax_t.set_xlabel("Time (s); shaded: the rest windows evaluated")
    fig.suptitle("Tool gravity compensation along the sweep", fontsize="medium")
    return fig
