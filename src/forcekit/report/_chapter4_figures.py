"""Figures of the chapter-4 study (identification of joint one), as the thesis' Figs 4.2-4.7.

Each function takes the study's outcome (:class:`forcekit.studies.Chapter4Outcome`
fields: the simulated experiments, the fitted models) and returns a
:class:`matplotlib.figure.Figure` drawn off-screen (Agg).

References
----------
Henriksson 2000, sec. 4.2-4.5, Figs 4.2-4.7.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from ..models import irb2000_joint1

if TYPE_CHECKING:
    from ..studies import Chapter4Outcome

__all__ = ["plot_step_response", "plot_prbs", "plot_bode", "plot_pole_zero", "plot_validation"]


_GRID = dict(color="0.88", linewidth=0.5)


def _figure(height: float, width: float = 6.4):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width, height), layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def plot_step_response(outcome: Chapter4Outcome):
    """Input torque and simulated measured velocity with the first-order fit (as Fig 4.2).

    Every record of this study is a simulated experiment, so the legends and
    titles say "simulated" where the thesis' figures say "measured" or "true".
    """
    o = outcome
    d, s = o.step_data, o.step_estimate
    fig = _figure(4.6)
    ax1, ax2 = fig.subplots(2, 1, sharex=True)
    ax1.plot(d.t, d.u[:, 0], color="black", linewidth=1.0)
    ax1.set_ylabel("Input (Nm)")
    ax1.set_title("Step response experiment (simulated)", fontsize="medium")
    t = d.t
    fit = np.where(t >= s.step_time, s.initial + s.gain * s.amplitude
                   * -np.expm1(-(t - s.step_time) / s.T), s.initial)
    ax2.plot(t, d.y[:, 0], color="0.55", linewidth=0.6, label="simulated experiment (differenced angle)")
    ax2.plot(t, fit, color="black", linewidth=1.2,
             label=f"first order: gain {s.gain:.3g} rad/s/Nm, T = {s.T:.3g} s")
    ax2.set_ylabel("Output (rad/sec)")
    ax2.set_xlabel("time (sec)")
    ax2.legend(fontsize="small", frameon=False, loc="lower right")
    for ax in (ax1, ax2):
        ax.grid(True, **_GRID)
    ax2.set_xlim(0, float(t[-1]))
    return fig


def plot_prbs(outcome: Chapter4Outcome):
    """The PRBS torque and the simulated measured motor angle (as Fig 4.3)."""
    o = outcome
    d = o.prbs_data
    fig = _figure(4.6)
    ax1, ax2 = fig.subplots(2, 1, sharex=True)
    ax1.step(d.t, d.u[:, 0], where="post", color="black", linewidth=0.5)
    ax1.set_ylabel("tau (Nm)")
    ax1.set_title("Excitation signal", fontsize="medium")
    ax2.plot(d.t, d.y[:, 0], color="black", linewidth=0.8)
    ax2.set_ylabel("phi1 (rad)")
    ax2.set_title("Process output (simulated experiment)", fontsize="medium")
    ax2.set_xlabel("time (sec)")
    for ax in (ax1, ax2):
        ax.grid(True, **_GRID)
    ax2.set_xlim(0, float(d.t[-1]))
    return fig


def plot_bode(outcome: Chapter4Outcome):
    """Bode plots: data (Welch), ARMAX (Fig 4.4), grey-box estimate and true plant (Fig 4.6).

    The Welch estimate is drawn where its coherence is at least 0.5 (not at the
    PRBS's spectral zeros, multiples of 40 Hz = 251 rad/s).
    """
    o = outcome
    import control

    w = np.logspace(0, 3, 600)
    fig = _figure(5.6)
    ax1, ax2 = fig.subplots(2, 1, sharex=True)
    curves = [(o.plant, dict(color="0.6", linewidth=2.6), "simulated plant"),
              (o.pem.model_, dict(color="black", linewidth=1.0), "grey-box PEM estimate"),
              (irb2000_joint1(), dict(color="black", linewidth=0.8, linestyle=":"),
               "thesis model (4.7)")]
    for model, style, label in curves:
        H = control.frequency_response(model.to_statespace(), w).complex.ravel()
        ax1.loglog(w, np.abs(H), label=label, **style)
        ax2.semilogx(w, np.degrees(np.unwrap(np.angle(H))), **style)
    fr = o.frequency_response
    keep = (fr.w <= w[-1]) & (np.asarray(fr.coherence) >= 0.5)
    ph = np.degrees(np.unwrap(np.angle(fr.H[keep])))
    ph -= 360.0 * np.round((ph[0] + 90.0) / 360.0)
    ax1.loglog(fr.w[keep], np.abs(fr.H[keep]), linestyle="none", marker=".", markersize=2.5,
               color="0.35", label="data (Welch estimate, coherence >= 0.5)")
    ax2.semilogx(fr.w[keep], ph, linestyle="none", marker=".", markersize=2.5, color="0.35")
    if o.armax is not None:
        wa = w[w < math.pi / o.armax.Ts_]
        Ha = o.armax.frequency_response(wa)
        pa = np.degrees(np.unwrap(np.angle(Ha)))
        pa -= 360.0 * np.round((pa[0] + 90.0) / 360.0)
        ax1.loglog(wa, np.abs(Ha), color="black", linewidth=0.9, linestyle="--",
                   label="ARMAX [4 2 2 1], h = 10 ms (Fig 4.4)")
        ax2.semilogx(wa, pa, color="black", linewidth=0.9, linestyle="--")
    ax1.set_ylabel("Magnitude (rad/Nm)")
    ax1.set_title("Bode plot of the estimated models", fontsize="medium")
    ax1.legend(fontsize="small", frameon=False, loc="lower left")
    ax2.set_ylabel("Phase (deg)")
    ax2.set_xlabel("Frequency (rad/sec)")
    for ax in (ax1, ax2):
        ax.grid(True, which="both", **_GRID)
    ax2.set_xlim(w[0], w[-1])
    return fig


def plot_pole_zero(outcome: Chapter4Outcome):
    """Poles (x) and zeros (o) of the grey-box estimate and of the simulated plant (as Fig 4.5).

    The continuous-time model's s plane: real part in 1/s, imaginary part in rad/s.
    """
    o = outcome
    import control

    fig = _figure(5.0, 5.4)
    ax = fig.subplots()
    for model, color, size, label in ((o.plant, "0.6", 11, "simulated plant"),
                                      (o.pem.model_, "black", 7, "estimated")):
        sys = model.to_statespace()
        p, z = control.poles(sys), control.zeros(sys)
        ax.plot(p.real, p.imag, linestyle="none", marker="x", color=color, markersize=size,
                label=f"poles, {label}")
        ax.plot(z.real, z.imag, linestyle="none", marker="o", markerfacecolor="none",
                color=color, markersize=size, label=f"zeros, {label}")
    ax.axhline(0, color="0.7", linewidth=0.5)
    ax.axvline(0, color="0.7", linewidth=0.5)
    ax.set_xlim(-150, 150)
    ax.set_ylim(-150, 150)
    ax.set_aspect("equal")
    ax.grid(True, **_GRID)
    ax.set_xlabel("Re s (1/s)")
    ax.set_ylabel("Im s (rad/s)")
    ax.set_title("Pole-zero plot (s plane)", fontsize="medium")
    ax.legend(fontsize="small", frameon=False, loc="lower left")
    return fig


def plot_validation(outcome: Chapter4Outcome):
    """The simulated experiment and the estimated model's simulation on the validation record.

    As Fig 4.7, whose "true process output" is here a simulated experiment.
    """
    o = outcome
    d = o.validation_data
    ys = o.pem.simulate(d, initial_state="estimate")
    fig = _figure(5.0)
    ax1, ax2 = fig.subplots(2, 1, sharex=True, height_ratios=(3, 1))
    ax1.plot(d.t, d.y[:, 0], color="0.6", linewidth=2.2, label="simulated experiment (process output)")
    ax1.plot(d.t, ys, color="black", linewidth=0.8,
             label=f"simulation of estimated ss-model (fit {o.validation_fit:.2f} %)")
    ax1.set_ylabel("position (rad)")
    ax1.set_title("Estimated model against the simulated experiment for a PRBS signal",
                  fontsize="medium")
    ax1.legend(fontsize="small", frameon=False, loc="best")
    ax2.plot(d.t, d.y[:, 0] - ys, color="black", linewidth=0.6)
    ax2.set_ylabel("error (rad)")
    ax2.set_xlabel("time (sec)")
    for ax in (ax1, ax2):
        ax.grid(True, **_GRID)
    ax2.set_xlim(0, float(d.t[-1]))
    return fig
