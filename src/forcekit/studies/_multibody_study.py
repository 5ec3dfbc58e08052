"""Impedance control in two dimensions on MuJoCo: the thesis' future work, in the report.

Registered as the scenario ``multibody-2d``: the two-link arm of
:class:`~forcekit.multibody.PlanarArm` presses the spring-mounted screen
(k = 2000 N/m, met at xc = 0.6 m) under task-space impedance control with the
reference 5 cm behind it, for three stiffnesses K.  Checks: the tip settles at
x_inf = (K xr + k xc)/(K + k) and pushes F_inf = k K (xr - xc)/(K + k), eqs.
(5.5)-(5.6) in meters -- within MuJoCo's contact penetration (< 10 um) and
0.1 % -- and stays at its z reference (a frictionless screen).

References
----------
Henriksson 2000, eqs. (5.5)-(5.6) and ch. 8; Todorov et al., IROS 2012 (MuJoCo).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from ..control import impedance_equilibrium
from ..multibody import PlanarArm, TaskSpaceImpedance, simulate_arm
from ..studies import CheckResult, ScenarioOutcome

__all__ = ["MultibodyStudy"]

NAME = "multibody-2d"
STIFFNESSES = (100.0, 200.0, 500.0)     # N/m
DEPTH = 0.05                            # m: the reference behind the screen
_SRC = "Henriksson 2000, eqs. (5.5)-(5.6), applied along the screen's normal (MuJoCo arm)"
_TWO_D = ("the thesis' future work (ch. 8): (5.5)-(5.6) carried to the task space of a two-link arm "
          "in MuJoCo; the arm, the screen on its spring and the gains are this scenario's")


class MultibodyStudy:
    """The planar arm pressing the screen, for several task-space stiffnesses."""

    name = NAME
    title = "Two dimensions on MuJoCo: task-space impedance control against the screen"
    source = "Henriksson 2000, ch. 8 (future work: more dimensions); forcekit.multibody"

    def run(self, progress: Callable[[int], Any] | None = None) -> ScenarioOutcome:
        arm = PlanarArm()
        xc, k = arm.screen_position, arm.screen_stiffness
        xr = xc + DEPTH
        checks, runs = [], []
        for K in STIFFNESSES:
            # D = 2 sqrt(K m) with m = 1 kg: about critical damping at the tip
            res = simulate_arm(arm, TaskSpaceImpedance(arm, K=K, D=2 * np.sqrt(K * 1.0)),
                               duration=8.0, reference=(xr, 0.0))
            x_inf, F_inf = impedance_equilibrium(K, k, xr, xc)
            x, z = res.tip[-1]
            F = res.force[-1]
            label = f"K = {K:g} N/m"
            checks += [
                CheckResult(f"x_inf ({label})", NAME, "final tip x", float(x), float(x_inf),
                            {"atol": 1e-5}, bool(abs(x - x_inf) <= 1e-5), _SRC, label, unit="m",
                            status="assumption", assumption=_TWO_D),
                CheckResult(f"F_inf ({label})", NAME, "final contact force", float(F), float(F_inf),
                            {"rtol": 1e-3}, bool(abs(F - F_inf) <= 1e-3 * abs(F_inf)), _SRC, label,
                            unit="N", status="assumption", assumption=_TWO_D),
                CheckResult(f"z held ({label})", NAME, "final |z - z_r|", float(abs(z)), None,
                            {"bound": 1e-9}, bool(abs(z) <= 1e-9),
                            "frictionless screen: no force along it", label, unit="m",
                            status="consistency", reason="the arm's own task-space law holds the "
                            "coordinate along the screen; the thesis has no second dimension"),
            ]
            runs.append((K, res, x_inf, F_inf))
            if progress is not None:
                progress(1)
        notes = ("The screen of (5.1) as a plate on a spring (k = 2000 N/m) met by a two-link arm "
                 "(0.5 m and 0.4 m, 2 kg and 1 kg) in a vertical plane; the law is (5.2) over "
                 "vectors, tau = J^T (K (x_r - x) - D J w) + g(q), from measured joint angles only "
                 "(w: filtered derivative s/(0.01 s + 1)), at 200 Hz over MuJoCo's 1 ms step. "
                 "MuJoCo's soft contact lets the tip sink a few micrometers into the plate; that is "
                 "the only departure from (5.5)-(5.6): "
                 + "; ".join(f"K = {K:g}: x = {r.tip[-1, 0]:.6f} m vs {xi:.6f}, F = {r.force[-1]:.4f} N "
                             f"vs {Fi:.4f}" for K, r, xi, Fi in runs) + ".")
        return ScenarioOutcome(NAME, self.title, self.source, (), tuple(checks),
                               ((NAME, lambda rs=tuple(runs), a=arm: _plot(rs, a)),), notes=notes)


def _plot(runs, arm):
    from matplotlib.figure import Figure

    fig = Figure(figsize=(9.0, 4.2))
    ax_path, ax_force = fig.subplots(1, 2, gridspec_kw={"width_ratios": (1.0, 1.3)})
    styles = ("-", "--", ":")
    xc = arm.screen_position
    lo, hi = arm.screen_height
    ax_path.axvline(xc, color="0.6", linewidth=3, label="screen at rest")
    for (K, res, x_inf, _), ls in zip(runs, styles):
        ax_path.plot(res.tip[:, 0], res.tip[:, 1], color="black", linestyle=ls, linewidth=1.0,
                     label=f"K = {K:g} N/m")
        ax_force.plot(res.t, res.force, color="black", linestyle=ls, linewidth=1.0, label=f"K = {K:g} N/m")
        ax_force.axhline(impedance_equilibrium(K, arm.screen_stiffness, xc + DEPTH, xc)[1],
                         color="0.6", linestyle=ls, linewidth=0.8)
    q = arm.inverse_kinematics((xc, 0.0))
    l1, l2 = arm.lengths
    elbow = (l1 * np.cos(q[0]), l1 * np.sin(q[0]))
    ax_path.plot([0, elbow[0], xc], [0, elbow[1], 0.0], color="0.4", linewidth=2.0, marker="o",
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
