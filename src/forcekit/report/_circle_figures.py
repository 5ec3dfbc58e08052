"""The circle on the tilted whiteboard: force, tracking error and the drawn path (Figs 5.6-5.8 in 3-D).

One figure per circle study: the normal force against time with its reference (and,
for impedance control, the quasi-static prediction of eq. (5.6) along the tilted
normal), the tangential tracking error, the path drawn in the board's plane against
the reference circle and, where offscreen rendering works, an image of the arm at
the board (never required: a note takes its place otherwise).

References
----------
Henriksson 2000, Figs 5.6-5.8 (force and joint positions while drawing the circle
on the tilted screen), ch. 8.
"""

from __future__ import annotations

import numpy as np

__all__ = ["plot_circle"]

_GRID = dict(color="0.9")


def plot_circle(title: str, law: str, t, normal_force, force_reference_N: float, window_start_s: float,
                tangential_error, drawn_uv, reference_uv, predicted_force=None, image_png: bytes | None = None,
                image_note: str = ""):
    """Force, tangential error and drawn path of one circle run (the figure's data are the study's).

    Parameters
    ----------
    title, law : str
        The figure's title and the law's name (the legend).
    t, normal_force : (N,) arrays
        Sample times (s) and the normal force the pen exerts on the board (N).
    force_reference_N : float
        The normal-force reference (impedance control: the nominal force of its
        reference depth).
    window_start_s : float
        Start of the drawing window the metrics are taken over (a gray line).
    tangential_error : (N,) array
        Distance in the board's plane between drawn and reference point (m).
    drawn_uv, reference_uv : (N, 2) arrays
        The drawn and the reference path in the board's plane (m, about the centre).
    predicted_force : (N,) array, optional
        The quasi-static prediction (impedance control).
    image_png : bytes, optional
        A rendered view of the arm at the board (PNG).
    image_note : str
        Why there is no image (shown in its place).
    """
    from matplotlib.figure import Figure

    t = np.asarray(t, dtype=float)
    fig = Figure(figsize=(10.0, 6.4), layout="constrained")
    grid = fig.add_gridspec(2, 2, width_ratios=(1.5, 1.0))
    ax_force = fig.add_subplot(grid[0, 0])
    ax_err = fig.add_subplot(grid[1, 0], sharex=ax_force)
    ax_path = fig.add_subplot(grid[0, 1])
    ax_img = fig.add_subplot(grid[1, 1])

    ax_force.plot(t, normal_force, color="black", linewidth=1.0, label=f"{law}: normal force")
    ax_force.axhline(force_reference_N, color="black", linestyle=":", linewidth=0.8,
                     label=f"reference {force_reference_N:g} N")
    if predicted_force is not None:
        ax_force.plot(t, predicted_force, color="0.55", linewidth=2.2, zorder=1.5,
                      label="prediction K_n k/(K_n + k) depth(x_r)")
    ax_err.plot(t, 1e3 * np.asarray(tangential_error, dtype=float), color="black", linewidth=1.0)
    for ax in (ax_force, ax_err):
        ax.axvline(window_start_s, color="0.6", linewidth=0.8, linestyle="--")
        ax.grid(True, **_GRID)
    ax_force.set_ylabel("Normal force (N)")
    f = np.asarray(normal_force, dtype=float)
    shown = t >= window_start_s
    top = max(2.0 * force_reference_N, 1.2 * float(np.max(f[shown])) if shown.any() else 0.0)
    ax_force.set_ylim(0.0, top)
    ax_force.legend(frameon=False, fontsize=7, loc="lower right")
    ax_force.set_title(title, fontsize="medium")
    ax_err.set_ylabel("Tangential error (mm)")
    ax_err.set_xlabel("time (sec); dashed: start of the drawing window")
    ax_err.set_xlim(0.0, float(t[-1]))

    ref = np.asarray(reference_uv, dtype=float)
    drawn = np.asarray(drawn_uv, dtype=float)
    ax_path.plot(1e3 * ref[:, 0], 1e3 * ref[:, 1], color="0.6", linewidth=2.4, label="reference")
    ax_path.plot(1e3 * drawn[shown, 0], 1e3 * drawn[shown, 1], color="black", linewidth=1.0,
                 label="drawn (drawing window)")
    ax_path.set_aspect("equal", adjustable="datalim")
    ax_path.set_xlabel("along the board (mm)")
    ax_path.set_ylabel("up the board (mm)")
    ax_path.set_title("Path in the board's plane", fontsize="medium")
    ax_path.legend(frameon=False, fontsize=7, loc="upper right")
    ax_path.grid(True, **_GRID)

    ax_img.set_axis_off()
    if image_png is not None:
        import io

        from matplotlib.image import imread

        ax_img.imshow(imread(io.BytesIO(image_png), format="png"))
        ax_img.set_title("The arm at the board", fontsize="medium")
    else:
        ax_img.text(0.5, 0.5, image_note or "no rendered image", ha="center", va="center",
                    fontsize=8, wrap=True, transform=ax_img.transAxes)
    return fig

