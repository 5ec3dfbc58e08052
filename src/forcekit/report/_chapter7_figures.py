"""Figures of chapter 7, identified and compensated: Figs 7.1-7.2 (resolver) and 7.3 (friction).

Drawn from the :class:`~forcekit.studies.FigureSpec` values of the studies
``resolver-fig7.1-7.2`` and ``friction-fig7.3`` (:mod:`forcekit.studies._chapter7`).

References
----------
Henriksson 2000, Figs 7.1-7.3 (differentiated position without and with the
compensation of the resolver nonlinearity; the friction problem), Fig 6.7.
"""

from __future__ import annotations

import numpy as np

__all__ = ["plot_resolver", "plot_friction_identified"]


def plot_resolver(t, measured, compensated, true):
    """Differentiated position as measured (Fig 7.1) and compensated (Fig 7.2), the true one in gray."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(8.0, 7.5), layout="constrained")
    axes = fig.subplots(3, 1, sharex=True)
    for ax, values, title in ((axes[0], measured, "Differentiated position measurement without resolver "
                               "compensation (cf. Fig 7.1)"),
                              (axes[1], compensated, "Differentiated position measurement with resolver "
                               "compensation (cf. Fig 7.2)")):
        ax.plot(t, values, color="black", linewidth=0.6)
        ax.plot(t, true, color="0.6", linewidth=0.8, linestyle="--", label="true (differentiated)")
        ax.set_ylabel("Diff. pos. (rad/s)")
        ax.set_title(title, fontsize="medium")
    axes[1].sharey(axes[0])
    axes[0].legend(frameon=False, fontsize=8, loc="lower left")
    axes[2].plot(t, np.asarray(measured) - true, color="black", linewidth=0.5, label="without compensation")
    axes[2].plot(t, np.asarray(compensated) - true, color="0.55", linewidth=0.5, label="with compensation")
    axes[2].set_ylabel("error (rad/s)")
    axes[2].set_title("Error of the differentiated position: ripple growing with the speed, noise",
                      fontsize="medium")
    axes[2].legend(frameon=False, fontsize=8, loc="lower left")
    axes[2].set_xlabel("time (sec)")
    for ax in axes:
        ax.grid(True, color="0.9")
    return fig


def plot_friction_identified(ramp, levels, simulated, velocities, torques, lines, push, release):
    """Fig 7.3 with the identified levels; the torque-velocity points and lines; the compensated push."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(11.0, 6.5), layout="constrained")
    grid = fig.add_gridspec(3, 2)
    axu, axq, axw = (fig.add_subplot(grid[i, 0]) for i in range(3))
    axu.plot(ramp.t[:-1], ramp.u[:-1], color="black", linewidth=1.0)
    for value, t, label, ls in ((levels.breakaway, levels.start_time, "break-away (identified)", "-"),
                                (levels.stick, levels.stop_time, "stick (identified)", "--")):
        axu.axhline(value, color="0.5", linestyle=ls, linewidth=0.8, label=f"{label} {value:.3f} Nm")
        axu.axvline(t, color="0.8", linewidth=0.8)
    axu.axhline(simulated.coulomb, color="0.5", linestyle=":", linewidth=0.8,
                label=f"Fc simulated {simulated.coulomb:g} Nm")
    axu.set_ylabel("Input torque (Nm)")
    axu.set_title("Visualisation of friction phenomena, identified (cf. Fig 7.3)", fontsize="medium")
    axu.legend(frameon=False, fontsize=7, loc="upper left")
    axq.plot(ramp.t, ramp.position_measured, color="black", linewidth=1.0)
    axq.set_ylabel("position (rad)")
    axw.plot(ramp.t, ramp.x[:, 1], color="black", linewidth=1.0)
    axw.set_ylabel("velocity (rad/sec)")
    axw.set_xlabel("time (sec)")
    axv = fig.add_subplot(grid[0:2, 1])
    axv.plot(velocities, torques, "o", color="black", markersize=4, label="constant-velocity runs")
    span = np.max(np.abs(velocities)) * 1.1
    for side, sign in ((np.linspace(0.0, span, 20), 1), (np.linspace(-span, 0.0, 20), -1)):
        fc = lines.coulomb_pos if sign > 0 else lines.coulomb_neg
        fv = lines.viscous_pos if sign > 0 else lines.viscous_neg
        if np.isfinite(fc):
            axv.plot(side, sign * fc + fv * side, color="0.4", linewidth=1.0)
    axv.axhline(0.0, color="0.85", linewidth=0.8)
    axv.axvline(0.0, color="0.85", linewidth=0.8)
    axv.set_xlabel("motor velocity (rad/sec)")
    axv.set_ylabel("torque (Nm)")
    axv.set_title(f"Coulomb {lines.coulomb:.3f} Nm, viscous {lines.viscous:.4f} Nm s/rad (LS per direction)",
                  fontsize="medium")
    axv.legend(frameon=False, fontsize=8, loc="upper left")
    axp = fig.add_subplot(grid[2, 1])
    plain, compensated = push
    axp.plot(plain.t, plain.x[:, 2], color="black", linewidth=1.0, label="with friction")
    axp.plot(compensated.t, compensated.x[:, 2], color="0.5", linewidth=1.0,
             label="with friction, Coulomb feedforward")
    axp.axvline(release, color="0.8", linewidth=0.8)
    axp.set_xlabel("time (sec)")
    axp.set_ylabel("Arm position (rad)")
    axp.set_title("Fig 6.7's push (compliance K = 5), released at 11 s", fontsize="medium")
    axp.legend(frameon=False, fontsize=7)
    for ax in (axu, axq, axw, axv, axp):
        ax.grid(True, color="0.9")
    return fig
