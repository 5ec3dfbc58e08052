"""The figure of a safe-gain map: the certified region over the simulated outcomes.

Drawn from the data of :func:`forcekit.studies._safe_gains.safe_gain_figure`
(``FigureSpec`` kind ``"safe-gains"``).

References
----------
Henriksson 2000, eqs. (5.8)-(5.9), (6.8); M. Johansson, *Piecewise linear
control systems*, PhD thesis, Lund 1999, Thm 4.1.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np


__all__ = ["plot_safe_gains"]

# one colour per simulated outcome (green converged, red diverged), as the stability maps
_OUTCOME_COLORS = {"converged": "#1a9850", "oscillating": "#fee08b", "diverged": "#d73027",
                   "error": "#bdbdbd"}


def _edges(values) -> tuple[np.ndarray, bool]:
    """Cell edges around the grid values: halfway in log when they span more than a decade."""
    v = np.asarray(values, float)
    log = bool(v.size > 1 and np.all(v > 0) and v.max() / v.min() > 10)
    u = np.log(v) if log else v
    if u.size == 1:
        e = np.array([u[0] - 0.5, u[0] + 0.5]) if not log else u[0] + np.array([-0.1, 0.1])
    else:
        mid = 0.5 * (u[1:] + u[:-1])
        e = np.concatenate([[u[0] - (mid[0] - u[0])], mid, [u[-1] + (u[-1] - mid[-1])]])
    return (np.exp(e) if log else e), log


def plot_safe_gains(stiffness: Sequence[float], damping: Sequence[float],
                    certificate: Sequence[Sequence[str]], simulated: Sequence[Sequence[str]], *,
                    title: str, controller: str = "", environment: str = "",
                    design_point: Sequence[float] | None = None, weights: bool = False):
    """The simulated outcome of each (K, D) cell, the robustly certified cells hatched and outlined.

    Cells whose certificate failed numerically ("trouble") are marked with a dot.

    Returns
    -------
    matplotlib.figure.Figure
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.colors import ListedColormap
    from matplotlib.figure import Figure
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch, Rectangle

    cats = list(_OUTCOME_COLORS)
    sim = np.array([[cats.index(s) if s in cats else cats.index("error") for s in row] for row in simulated],
                   dtype=float)
    cert = np.array([[c for c in row] for row in certificate], dtype=object)
    xe, xlog = _edges(np.asarray(stiffness, float))
    ye, ylog = _edges(np.asarray(damping, float))
    fig = Figure(figsize=(6.8, 5.2), layout="constrained")
    FigureCanvasAgg(fig)
    ax = fig.subplots()
    ax.pcolormesh(xe, ye, sim, cmap=ListedColormap(list(_OUTCOME_COLORS.values())), vmin=-0.5,
                  vmax=len(cats) - 0.5, edgecolors="0.85", linewidth=0.3)
    for j, i in zip(*np.nonzero(cert == "certified")):
        ax.add_patch(Rectangle((xe[i], ye[j]), xe[i + 1] - xe[i], ye[j + 1] - ye[j], fill=False,
                               hatch="///", edgecolor="0.1", linewidth=1.2))
    for j, i in zip(*np.nonzero(cert == "trouble")):
        ax.plot(np.sqrt(xe[i] * xe[i + 1]) if xlog else 0.5 * (xe[i] + xe[i + 1]),
                np.sqrt(ye[j] * ye[j + 1]) if ylog else 0.5 * (ye[j] + ye[j + 1]), "k.", markersize=4)
    handles = [Patch(facecolor=c, edgecolor="0.6", label=f"simulated: {n}") for n, c in _OUTCOME_COLORS.items()]
    handles.append(Patch(facecolor="none", edgecolor="0.1", hatch="///", label="certified robustly"))
    if np.any(cert == "trouble"):
        handles.append(Line2D([], [], color="k", marker=".", markersize=4, linestyle="none",
                              label="certificate: numerical trouble"))
    if design_point is not None:
        ax.plot(*design_point, marker="*", color="black", markersize=13, markerfacecolor="white",
                linestyle="none")
        handles.append(ax.lines[-1])
        handles[-1].set_label(f"design point K = {design_point[0]:g}, D = {design_point[1]:g}")
    if xlog:
        ax.set_xscale("log")
    if ylog:
        ax.set_yscale("log")
    ax.set_xlim(xe[0], xe[-1])
    ax.set_ylim(ye[0], ye[-1])
    # the observer law's K and D are the LQR weights of (6.1)-(6.2)
    ax.set_xlabel("LQR weight K (motor position)" if weights else "desired stiffness K (N/rad)")
    ax.set_ylabel("LQR weight D (motor velocity)" if weights else "desired damping D (N s/rad)")
    ax.legend(handles=handles, fontsize="x-small", loc="upper center", bbox_to_anchor=(0.5, -0.12),
              ncol=3, frameon=False)
    ax.set_title(title, fontsize="small")
    return fig
