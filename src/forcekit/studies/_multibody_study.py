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
from ._figure_specs import FigureSpec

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
                               (self._figure(tuple(runs), arm),), notes=notes)

    @staticmethod
    def _figure(runs: tuple, arm: PlanarArm) -> FigureSpec:
        """The tip paths and forces, with the arm drawn at its contact pose (tip on the screen)."""
        xc = arm.screen_position
        q = arm.inverse_kinematics((xc, 0.0))
        l1, _ = arm.lengths
        elbow = (l1 * np.cos(q[0]), l1 * np.sin(q[0]))
        return FigureSpec(NAME, "multibody", {
            "runs": runs, "screen_position": xc, "screen_height": arm.screen_height,
            "arm_at_contact": ((0, 0), elbow, (xc, 0.0))})
