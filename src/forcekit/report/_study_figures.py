"""Figures of the Python-defined studies: what each study computed, drawn off-screen.

Each function takes the values a study put in its :class:`~forcekit.studies.FigureSpec`
(``spec.data`` as keywords) and returns a :class:`matplotlib.figure.Figure`.

References
----------
Henriksson 2000, sec. 5.4 and Appendix A (the cells of (5.9)), Fig 7.3 and Figs 6.4, 6.7
(friction), ch. 8 (two dimensions); Janot et al. 2019 (EMPS); DaISy 96-009 (robot arm).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from .._core.errors import ParameterError

if TYPE_CHECKING:
    from ..studies import StabilityMap

__all__ = ["plot_cells", "plot_map", "plot_friction", "plot_multibody", "plot_protective_stop",
           "plot_emps", "plot_robot_arm"]


# --- the cells of a piecewise affine system (stability-5.4) ---------------------------------

def _region_text(G, g, names=()) -> str:
    parts = []
    for row, gi in zip(G, g):
        terms = []
        for j, c in enumerate(row):
            if c == 0:
                continue
            name = names[j] if j < len(names) else f"x{j + 1}"
            name = f"({name})" if any(op in name for op in "+-") else name
            mag = "" if abs(c) == 1 else f"{abs(c):g} "
            terms.append(f"{'-' if c < 0 else '+'} {mag}{name}")
        text = " ".join(terms).lstrip("+ ")
        if text.startswith("- "):
            text = "-" + text[2:]
        parts.append(f"{text} + {gi:g} >= 0" if gi >= 0 else f"{text} - {-gi:g} >= 0")
    return "; ".join(parts) or "everywhere"


def plot_cells(rows, trajectory: dict | None = None, *, title: str = "Cells of the piecewise affine system",
               names=()):
    """The cells as a table (region, A_i, a_i) and, when given, the flow from rest and V along it."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    rows = list(rows)
    blocks = []
    for i, r in enumerate(rows):
        A = np.asarray(r["A"])
        a = np.asarray(r["a"])
        width = max(len(f"{x:g}") for x in np.concatenate([A.ravel(), a])) + 1
        lines = [f"cell {i + 1}, {r['label']}:", f"  {_region_text(np.asarray(r['G']), np.asarray(r['g']), names)}"]
        for row, ai in zip(A, a):
            lines.append("  [" + " ".join(f"{x:>{width}g}" for x in row) + " ]  [" + f"{ai:>{width}g}" + " ]")
        blocks.append("\n".join(lines))
    text = "\n\n".join(blocks) + "\n\ndx/dt = A_i x + a_i in cell i"
    fig = Figure(figsize=(11.0, 4.6), layout="constrained")
    FigureCanvasAgg(fig)
    if trajectory is None:
        ax_text = fig.subplots()
    else:
        grid = fig.add_gridspec(2, 2, width_ratios=(1.15, 1.0))
        ax_text = fig.add_subplot(grid[:, 0])
        ax_x = fig.add_subplot(grid[0, 1])
        ax_v = fig.add_subplot(grid[1, 1], sharex=ax_x)
        t = trajectory["t"]
        ax_x.plot(t, trajectory["x3"], color="black", linewidth=1.0, label="arm position")
        ax_x.axhline(trajectory["xc"], color="0.5", linewidth=0.8, linestyle="--", label="surface xc")
        ax_x.axhline(trajectory["x_inf"], color="0.5", linewidth=0.8, linestyle=":", label="x_inf")
        ax_x.set_ylabel("Position (rad)")
        ax_x.legend(fontsize="small", frameon=False, loc="lower right")
        ax_v.semilogy(t, trajectory["V"], color="black", linewidth=1.0)
        ax_v.set_ylabel("V(x(t))")
        ax_v.set_xlabel("time (sec)")
        ax_x.set_title("the flow of (5.9) from rest at 0, and V along it", fontsize="medium")
        for ax in (ax_x, ax_v):
            ax.grid(True, color="0.88", linewidth=0.5)
    ax_text.axis("off")
    ax_text.text(0.0, 1.0, text, family="monospace", fontsize=8.5, va="top", ha="left",
                 transform=ax_text.transAxes)
    fig.suptitle(title, fontsize="medium")
    return fig


# --- a stability map ----------------------------------------------------------------------

# categorical colour maps (one colour per outcome, read off the colour bars): green for
# certified / settled, red for diverged, neutral for inconclusive or failed evaluations
_CERT_COLORS = {"certified": "#1a9850", "not certified": "#f0f0f0", "trouble": "#9e9ac8"}
_SIM_COLORS = {"settled": "#1a9850", "not settled": "#fee08b", "diverged": "#d73027",
               "chattering": "#fc8d59", "error": "#bdbdbd"}


def _edges(values: np.ndarray) -> tuple[np.ndarray, bool]:
    v = np.asarray(values, float)
    if v.size == 1:
        return np.array([v[0] - 0.5, v[0] + 0.5]) if v[0] == 0 else v[0] * np.array([0.9, 1.1]), False
    log = bool(np.all(v > 0) and v.size > 2 and np.allclose(np.diff(np.log(v)), np.log(v[1] / v[0]), rtol=1e-6)
               and not np.allclose(np.diff(v), v[1] - v[0], rtol=1e-6))
    u = np.log(v) if log else v
    mid = 0.5 * (u[1:] + u[:-1])
    e = np.concatenate([[u[0] - (mid[0] - u[0])], mid, [u[-1] + (u[-1] - mid[-1])]])
    return (np.exp(e) if log else e), log


def plot_map(smap: StabilityMap, *, title: str | None = None):
    """Certified region (left) beside the simulated outcomes (right) on the first two axes.

    Each panel is a categorical colour map with a colour bar naming the
    outcomes; the certified cells are hatched over the simulated outcomes.  Maps
    with more than two axes need the others fixed (one value).

    Returns
    -------
    matplotlib.figure.Figure
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.colors import ListedColormap
    from matplotlib.figure import Figure
    from matplotlib.patches import Rectangle

    spec = smap.spec
    names = list(spec.axes)
    swept = [n for n in names if len(spec.axes[n]) > 1] or names[:1]
    if len(swept) > 2:
        raise ParameterError(f"plot_map: {len(swept)} swept axes ({', '.join(swept)}): the figure shows "
                             "at most two; fix the others or use the table")
    cert = smap.field("certified").reshape(-1, order="F")
    sim = smap.field("simulated").reshape(-1, order="F")
    shape = spec.shape
    # indices along the (at most two) swept axes
    sel = [names.index(n) for n in swept]
    xname = swept[0]
    yname = swept[1] if len(swept) > 1 else None
    nx = shape[sel[0]]
    ny = shape[sel[1]] if yname else 1
    cert_code = np.full((ny, nx), 2.0)
    sim_code = np.full((ny, nx), 4.0)
    sim_cats = list(_SIM_COLORS)
    for flat, rec in enumerate(smap.records):
        idx = np.unravel_index(flat, shape, order="F")
        i, j = idx[sel[0]], (idx[sel[1]] if yname else 0)
        c = cert[flat]
        cert_code[j, i] = 0.0 if c is True else (1.0 if c is False else 2.0)
        s = sim[flat]
        sim_code[j, i] = float(sim_cats.index(s)) if s in sim_cats else 4.0
    xe, xlog = _edges(np.asarray(spec.axes[xname]))
    ye, ylog = _edges(np.asarray(spec.axes[yname])) if yname else (np.array([0.0, 1.0]), False)
    fig = Figure(figsize=(10.0, 4.4), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(1, 2, sharex=True, sharey=True)
    cmap_c = ListedColormap(list(_CERT_COLORS.values()))
    cmap_s = ListedColormap(list(_SIM_COLORS.values()))
    for ax, code, cmap, names_c, ttl in (
            (axes[0], cert_code, cmap_c, list(_CERT_COLORS), "certified (Lyapunov/Popov)"),
            (axes[1], sim_code, cmap_s, sim_cats, "simulated (sampled-data loop); hatched: certified")):
        n = len(names_c)
        mesh = ax.pcolormesh(xe, ye, code, cmap=cmap, vmin=-0.5, vmax=n - 0.5, edgecolors="0.8",
                             linewidth=0.3)
        bar = fig.colorbar(mesh, ax=ax, ticks=np.arange(n), location="bottom", shrink=0.9,
                           aspect=40, pad=0.02)
        bar.ax.set_xticklabels(names_c, fontsize="small")
        bar.ax.tick_params(length=0)
        ax.set_title(ttl, fontsize="medium")
        ax.set_xlabel(xname)
        if xlog:
            ax.set_xscale("log")
        if ylog:
            ax.set_yscale("log")
    # the certified cells hatched over the simulated outcomes
    for j, i in zip(*np.nonzero(cert_code == 0.0)):
        axes[1].add_patch(Rectangle((xe[i], ye[j]), xe[i + 1] - xe[i], ye[j + 1] - ye[j], fill=False,
                                    hatch="///", edgecolor="0.15", linewidth=0.0))
    if yname:
        axes[0].set_ylabel(yname)
    else:
        axes[0].set_yticks([])
    fixed = ", ".join(f"{k} = {v:g}" if isinstance(v, float) else f"{k} = {v}"
                      for k, v in spec.fixed.items() if k not in ("solver", "Ts"))
    fig.suptitle(title or f"Stability map ({spec.kind}): {fixed}", fontsize="small")
    return fig


# --- friction (friction-7.2) --------------------------------------------------------------

def plot_friction(ramp, releases, release: float):
    """The torque ramp of Fig 7.3 (input, position, velocity) beside the released pushes
    of Figs 6.4 and 6.7 (``releases``: scenario -> (law, {with friction: (residual, result)}))."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(10.0, 6.0), layout="constrained")
    grid = fig.add_gridspec(3, 2)
    axu, axq, axw = (fig.add_subplot(grid[i, 0]) for i in range(3))
    axu.plot(ramp.t[:-1], ramp.u[:-1], color="black", linewidth=1.0)
    axu.set_ylabel("Input torque (Nm)")
    axu.set_title("Visualisation of friction phenomena (cf. Fig 7.3)")
    axq.plot(ramp.t, ramp.x[:, 0], color="black", linewidth=1.0)
    axq.set_ylabel("position (rad)")
    axw.plot(ramp.t, ramp.x[:, 1], color="black", linewidth=1.0)
    axw.set_ylabel("velocity (rad/sec)")
    axw.set_xlabel("time (sec)")
    ax_rel = fig.add_subplot(grid[:, 1])
    for (name, (law, fractions)), color in zip(releases.items(), ("black", "0.45")):
        for with_f, ls in ((False, ":"), (True, "-")):
            res = fractions[with_f][1]
            ax_rel.plot(res.t, res.x[:, 2], color=color, linestyle=ls, linewidth=1.0,
                        label=f"{law}, {'with' if with_f else 'no'} friction")
    ax_rel.axvline(release, color="0.7", linewidth=0.8)
    ax_rel.set_xlabel("time (sec)")
    ax_rel.set_ylabel("Arm position (rad)")
    ax_rel.set_title("A 50 N push released at 11 s (Figs 6.4, 6.7)")
    ax_rel.legend(frameon=False, fontsize=8)
    for ax in (axu, axq, axw, ax_rel):
        ax.grid(True, color="0.9")
    return fig


# --- two dimensions (multibody-2d) --------------------------------------------------------

def plot_multibody(runs, screen_position: float, screen_height, arm_at_contact):
    """The tip paths against the screen and the contact forces of the two-link arm.

    ``runs``: (K, result, x_inf, F_inf) per stiffness; ``arm_at_contact``: the
    points (base, elbow, tip) of the arm with its tip at the screen.
    """
    from matplotlib.figure import Figure

    fig = Figure(figsize=(9.0, 4.2))
    ax_path, ax_force = fig.subplots(1, 2, gridspec_kw={"width_ratios": (1.0, 1.3)})
    styles = ("-", "--", ":")
    xc = screen_position
    lo, hi = screen_height
    ax_path.axvline(xc, color="0.6", linewidth=3, label="screen at rest")
    for (K, res, x_inf, F_inf), ls in zip(runs, styles):
        ax_path.plot(res.tip[:, 0], res.tip[:, 1], color="black", linestyle=ls, linewidth=1.0,
                     label=f"K = {K:g} N/m")
        ax_force.plot(res.t, res.force, color="black", linestyle=ls, linewidth=1.0, label=f"K = {K:g} N/m")
        ax_force.axhline(F_inf, color="0.6", linestyle=ls, linewidth=0.8)
    ax_path.plot([p[0] for p in arm_at_contact], [p[1] for p in arm_at_contact], color="0.4",
                 linewidth=2.0, marker="o",
                 markersize=4, label="arm at contact")
    ax_path.set_xlim(-0.05, xc + 0.1)
    ax_path.set_ylim(min(lo, -0.45), 0.2)
    ax_path.set_aspect("equal")
    ax_path.set_xlabel("x (m)")
    ax_path.set_ylabel("z (m)")
    ax_path.set_title("Tip path")
    ax_path.legend(frameon=False, fontsize=7, loc="lower left")
    ax_force.set_xlabel("time (sec)")
    ax_force.set_ylabel("Contact force (N)")
    ax_force.set_title("Force; gray: F_inf of (5.6)")
    ax_force.legend(frameon=False, fontsize=8)
    for ax in (ax_path, ax_force):
        ax.grid(True, color="0.9")
    fig.tight_layout()
    return fig


# --- the runtime loop (runtime-loop) ------------------------------------------------------

def plot_protective_stop(rep, force_limit: float):
    """Position, force (with its limit) and torque of a loop run that ends in a protective stop."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(7.5, 5.6))
    ax1, ax2, ax3 = fig.subplots(3, 1, sharex=True)
    t = rep.t
    ax1.plot(t, rep.position, color="black", linewidth=1.0)
    ax1.set_ylabel("Position (rad)")
    ax2.plot(t, rep.force, color="black", linewidth=1.0, label="force sensor (simulated joint)")
    ax2.axhline(force_limit, color="gray", linestyle="--", linewidth=0.8, label="force limit")
    ax2.set_ylabel("Force (N)")
    ax2.legend(frameon=False, loc="center left")
    ax3.step(t, rep.command, where="post", color="gray", linewidth=0.8, label="controller command")
    ax3.step(t, rep.torque, where="post", color="black", linewidth=1.0, label="applied torque")
    ax3.set_ylabel("Torque (Nm)")
    ax3.set_xlabel("time (sec)")
    ax3.legend(frameon=False, loc="upper right")
    if rep.fault is not None:
        for ax in (ax1, ax2, ax3):
            ax.axvline(rep.fault.t, color="0.6", linewidth=0.8, linestyle=":")
        ax1.set_title(f"Fig 5.4 controller in the loop: protective stop ({rep.fault.kind}) "
                      f"at t = {rep.fault.t:.3f} s")
    for ax in (ax1, ax2, ax3):
        ax.grid(True, color="0.9")
    fig.tight_layout()
    return fig


# --- measured data (measured-data) --------------------------------------------------------

def plot_emps(record, sim):
    """The EMPS pulses record against the identified model's closed-loop simulation, and the error."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(7.5, 5.0))
    ax1, ax2 = fig.subplots(2, 1, sharex=True)
    ax1.plot(record.t, record.qm, color="black", linewidth=1.0, label="measured")
    ax1.plot(sim.t, sim.q, color="gray", linestyle="--", linewidth=1.0, label="identified model, closed loop")
    ax1.set_ylabel("Position (m)")
    ax1.legend(frameon=False)
    ax2.plot(sim.t, 1e6 * (sim.q - record.qm[: sim.q.size]), color="black", linewidth=0.8)
    ax2.set_ylabel("Error (um)")
    ax2.set_xlabel("time (sec)")
    ax1.set_title("EMPS pulses file: measured vs simulated position")
    for ax in (ax1, ax2):
        ax.grid(True, color="0.9")
    fig.tight_layout()
    return fig


def plot_robot_arm(measured, simulations):
    """The DaISy robot arm's validation half against each model's simulation.

    ``simulations``: (label, simulated output, simulation fit in %) per model.
    """
    from matplotlib.figure import Figure

    fig = Figure(figsize=(7.5, 3.6))
    ax = fig.subplots()
    y = np.asarray(measured)
    ax.plot(np.arange(y.size), y, color="black", linewidth=1.0, label="measured")
    for (label, simulated, fit), style in zip(simulations, ("--", ":")):
        ax.plot(np.arange(y.size), simulated, color="gray", linestyle=style, linewidth=1.0,
                label=f"{label} ({fit:.1f} %)")
    ax.set_xlabel("sample (validation half)")
    ax.set_ylabel("Arm acceleration")
    ax.set_title("DaISy robot arm: validation simulation")
    ax.legend(frameon=False)
    ax.grid(True, color="0.9")
    fig.tight_layout()
    return fig
