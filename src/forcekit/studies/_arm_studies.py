"""The three-joint arm on MuJoCo: holding still, the push test and Fig 5.4 along one axis.

Three studies of the shipped arm (:func:`~forcekit.multibody.irb2000_arm`) under
:class:`~forcekit.multibody.CartesianImpedance`, with the joint velocities from
the law's observer (the default):

* ``arm-gravity-hold``: K = D = 0 (zero commanded wrench), gravity compensation
  from the law's own model copy: the tool drifts less than 1 mm in 10 s from
  each of three poses; without the compensation it falls (how fast: reported).
* ``arm-push``: ``MujocoArm.apply_force`` pushes the tool along x, y and z in
  turn (half the force, then all of it, then released); the steady-state
  increments give the stiffness per axis, within 5 % of the commanded
  anisotropic K; after the release the tool returns to its reference, and the
  release transient's damping is set beside the commanded D.
* ``arm-one-axis``: the one-axis reduction of Fig 5.4: the untilted board, the
  impedance along its normal only, the thesis' numbers scaled by a length per
  motor radian r: the equilibria (5.5)-(5.6), 8.5 r and 7.5 N for K = 5.

The observers' comparison (``arm-observers``) is in :mod:`._arm_observers`.

References
----------
Henriksson 2000, eqs. (5.2)-(5.6), Fig 5.4, ch. 8; Hogan 1985 (impedance control);
Khatib 1987 (task-space inertia).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from ..control import impedance_equilibrium
from ._arm_runs import (AXES, critical_damping, fit_release, hold_run, make_arm, measured_stiffness,
                        one_axis_run, push_run, task_inertia)
from ._figure_specs import FigureSpec
from ._scenario import CheckResult, ScenarioOutcome

__all__ = ["ArmGravityHoldStudy", "ArmPushStudy", "ArmOneAxisStudy", "POSE_OFFSETS", "PUSH_K",
           "push_setup"]

COMMANDS = ("reproduce", "simulate")
_ISSUE = "forcekit issue: force control of whole arms (done-when)"
#: start poses of the hold: the arm's home and another, reaching out and up (offsets from home, rad);
#: two, to keep the study's 10 s runs to a few seconds of reproduce
POSE_OFFSETS = ((0.0, 0.0, 0.0), (0.35, -0.25, 0.3))
# N/m: anisotropic on purpose, and stiff enough that each level settles in 0.6 s (the task
# inertia is up to 22 kg along x)
PUSH_K = (1000.0, 1500.0, 2500.0)
PUSH_ZETA = 0.7                     # damping ratio of the law's D against Lambda
PUSH_FORCE = 10.0                   # N: the full push, reached from half of it
PUSH_LEVEL_S, PUSH_RELEASE_S = 0.6, 0.8
_NO_GRAVITY = ("the thesis' joint 1 turns about a vertical axis: it has no gravity to compensate; "
               "the bound is the issue's")


def _pose(offset) -> tuple:
    return tuple(float(a + b) for a, b in zip(make_arm("rigid").home, offset))


def _check(name, scenario, quantity, value, expected, tol, passed, source, run="", unit="", **kw):
    return CheckResult(name, scenario, quantity, float(value), None if expected is None else float(expected),
                       dict(tol), bool(passed), source, run, unit=unit, **kw)


# --- arm-gravity-hold -------------------------------------------------------------------------

class ArmGravityHoldStudy:
    """Zero commanded wrench, gravity compensated from the law's model: the arm stays put."""

    name = "arm-gravity-hold"
    title = "The three-joint arm held by gravity compensation alone (zero commanded wrench)"
    source = "forcekit issue: force control of whole arms; Henriksson 2000, ch. 8 (full dynamics)"
    commands = COMMANDS

    def __init__(self, *, duration_s: float = 10.0, fall_s: float = 0.5, poses=POSE_OFFSETS,
                 kind: str = "rigid") -> None:
        self.duration_s, self.fall_s, self.poses, self.kind = duration_s, fall_s, tuple(poses), kind
        self.run_count = len(self.poses) + 1

    def run(self, progress: Callable[[int], Any] | None = None) -> ScenarioOutcome:
        holds, checks = [], []
        for i, offset in enumerate(self.poses):
            hold = hold_run(self.kind, _pose(offset), self.duration_s)
            holds.append((f"pose {i}", _pose(offset), hold))
            label = f"pose {i}, q = ({', '.join(f'{a:.2f}' for a in _pose(offset))}) rad"
            checks.append(_check(
                f"drift ({label})", self.name, f"max tool drift over {self.duration_s:g} s",
                1e3 * hold.max_drift, None, {"bound": 1.0}, 1e3 * hold.max_drift <= 1.0, _ISSUE, label,
                unit="mm", status="consistency", reason=_NO_GRAVITY))
            if progress is not None:
                progress(1)
        fall = hold_run(self.kind, _pose(self.poses[0]), self.fall_s, gravity_compensation=False)
        fallen = 1e3 * fall.max_drift
        checks.append(_check(
            "falls without gravity compensation (pose 0)", self.name,
            f"tool drift after {self.fall_s:g} s without g(q)", fallen, None, {"min": 10.0},
            fallen >= 10.0, "the arm's own weight (MuJoCo), joint friction included", "pose 0",
            unit="mm", status="consistency",
            reason="without g(q) the arm falls: the hold is the compensation's doing, not friction's"))
        if progress is not None:
            progress(1)
        notes = (f"CartesianImpedance with K = D = 0 (zero commanded wrench), gravity and Coriolis "
                 f"compensation from the law's own model copy (Arm.rigid()), velocities from the joint "
                 f"observer, for {self.duration_s:g} s from rest: maximum tool drift "
                 + ", ".join(f"{lab} {1e3 * h.max_drift:.3g} mm" for lab, _, h in holds)
                 + f" (bound 1 mm; zero to the last digit: the law's model copy is the simulated arm's "
                 "own, so g(q) cancels the weight exactly and the tool never starts to move -- a model "
                 "error would show here). Without gravity compensation the tool falls {fallen:.1f} mm in "
                 f"{self.fall_s:g} s (1 cm after {fall.time_to(0.01):.3g} s).")
        figure = FigureSpec(self.name, "arm-gravity-hold", {
            "holds": [(lab, h.t, h.drift) for lab, _, h in holds],
            "fall": (fall.t, fall.drift), "bound_m": 1e-3})
        return ScenarioOutcome(self.name, self.title, self.source, (), tuple(checks), (figure,),
                               notes=notes)


# --- arm-push ---------------------------------------------------------------------------------

def push_setup(K=PUSH_K, zeta: float = PUSH_ZETA):
    """The push test's pose (home), K, the law's D and the task-space inertia Lambda (3x3).

    D is ``zeta`` times the critical damping 2 sqrt(K_i Lambda_ii) along each axis
    (the law cancels the joints' own viscous damping, its default).
    """
    q0 = _pose((0.0, 0.0, 0.0))
    rigid = make_arm("rigid")
    D = tuple(float(d) for d in critical_damping(rigid, q0, K, zeta))
    return q0, tuple(float(k) for k in K), D, task_inertia(rigid, q0)


def push_checks(scenario: str, run, windows, K, force_N: float, label: str, *, release: bool):
    """The stiffness per axis (within 5 %) and, with ``release``, the return to the reference."""
    per_axis, full, deflection, residual = measured_stiffness(run, force_N, windows)
    checks = []
    for a, axis in enumerate(AXES):
        err = abs(per_axis[a] - K[a]) / K[a]
        checks.append(_check(
            f"stiffness {axis} ({label})", scenario, f"steady-state dF/dx along {axis}", per_axis[a], K[a],
            {"rtol": 0.05}, err <= 0.05, _ISSUE + ": commanded K within 5 % per axis", label, unit="N/m",
            status="consistency", reason="the commanded stiffness of the arm's own law; the thesis' "
            "stiffness is along one joint"))
    if release:
        back = float(np.max(np.linalg.norm(residual, axis=0) / np.linalg.norm(deflection, axis=0)))
        checks.append(_check(
            f"returns after release ({label})", scenario,
            "largest offset after a release / the push's deflection", back, None, {"bound": 0.1},
            back <= 0.1, "impedance: the deflection springs back to the reference, up to Coulomb "
            "friction's deadband", label, status="consistency",
            reason="the joints' friction (0.5, 0.5, 0.2 N m) stops the tool short of the reference, "
            "as it stops it short of F/K under the push (the plain F/x is off by as much)"))
    return checks, per_axis, full, deflection, residual


class ArmPushStudy:
    """Push the tool along x, y, z in turn; the steady-state deflection gives the stiffness."""

    name = "arm-push"
    title = "Push-and-release test of the Cartesian impedance: the commanded stiffness per axis"
    source = "forcekit issue: force control of whole arms; Hogan 1985; Henriksson 2000, eq. (5.2)"
    commands = COMMANDS
    run_count = 1

    def __init__(self, *, K=PUSH_K, zeta: float = PUSH_ZETA, force_N: float = PUSH_FORCE,
                 level_s: float = PUSH_LEVEL_S, release_s: float = PUSH_RELEASE_S,
                 velocity: str = "observer") -> None:
        self.K, self.zeta, self.force_N = tuple(K), zeta, force_N
        self.level_s, self.release_s, self.velocity = level_s, release_s, velocity

    def run(self, progress: Callable[[int], Any] | None = None) -> ScenarioOutcome:
        q0, K, D, lam = push_setup(self.K, self.zeta)
        run, windows = push_run("rigid", q0, K, D, self.force_N, self.level_s, self.release_s,
                                self.velocity)
        label = f"K = ({', '.join(f'{k:g}' for k in K)}) N/m"
        checks, per_axis, full, deflection, residual = push_checks(
            self.name, run, windows, K, self.force_N, label, release=True)
        damping = [fit_release(run, a, w[1], w[2], per_axis[a]) for a, w in enumerate(windows)]
        zeta_cmd = [D[a] / (2 * np.sqrt(K[a] * lam[a, a])) for a in range(3)]
        coupling = float(np.max(np.abs(full - np.diag(np.diag(full)))) / np.min(np.diag(full)))
        if progress is not None:
            progress(1)
        notes = (
            f"CartesianImpedance at the home pose, {label}, D = ({', '.join(f'{d:.1f}' for d in D)}) "
            f"N s/m (the law cancels the joints' own viscous damping: D is the task damping), a damping "
            f"ratio {self.zeta:g} against the task-space inertia diag(Lambda) = ({', '.join(f'{x:.2f}' for x in np.diag(lam))}) kg "
            f"(Lambda = (J M^-1 J^T)^-1); velocities from the {self.velocity}. MujocoArm.apply_force "
            f"pushes the tool with {self.force_N / 2:g} N then {self.force_N:g} N along each axis "
            f"({self.level_s:g} s each), then releases it for {self.release_s:g} s. Measured stiffness "
            "K_a = (F/2) / (x_a(F) - x_a(F/2)), each x the "
            "mean tool position over the last 0.1 s of its level (the increment cancels the deadband "
            "joint friction leaves around a static equilibrium): "
            + ", ".join(f"{ax} {k:.1f} N/m ({100 * (k / kc - 1):+.2f} %)"
                        for ax, k, kc in zip(AXES, per_axis, K))
            + f"; the 3x3 stiffness from the three increments (least squares, K dX = (F/2) I) has "
            f"off-diagonal terms up to {100 * coupling:.2f} % of the smallest diagonal one (friction "
            f"couples the axes; the law's K is diagonal). Deflection at {self.force_N:g} N: "
            + ", ".join(f"{ax} {1e3 * deflection[a, a]:.2f} mm" for a, ax in enumerate(AXES))
            + "; offset after release: " + ", ".join(f"{ax} {1e3 * np.linalg.norm(residual[:, a]):.3f} mm"
                                                    for a, ax in enumerate(AXES))
            + " (joint friction's deadband). Plain F/x at the full push, friction included: "
            + ", ".join(f"{ax} {100 * (self.force_N / deflection[a, a] / K[a] - 1):+.1f} %"
                        for a, ax in enumerate(AXES))
            + ". Release transient along the push (least squares of x'' + a x' + b x = 0): damping "
            "ratio " + ", ".join(
                f"{ax} {z:.2f} (commanded {zc:.2f}; D {dm:.0f} N s/m vs {dc:.0f})"
                for ax, (z, dm), zc, dc in zip(AXES, damping, zeta_cmd, D))
            + " (one axis of a coupled system: Lambda has off-diagonal terms, and friction adds to "
            "the damping).")
        figure = FigureSpec(self.name, "arm-push", {
            "t": run.t, "tool": run.tool - run.reference, "push": run.push, "windows": windows,
            "K": K, "measured": tuple(float(k) for k in per_axis), "title": label,
            "damping": tuple((float(dm), float(dc)) for (_, dm), dc in zip(damping, D))})
        return ScenarioOutcome(self.name, self.title, self.source, (), tuple(checks), (figure,),
                               notes=notes)


# --- arm-one-axis -----------------------------------------------------------------------------

#: Fig 5.4's (K N/rad, D N s/rad); k = 5 N/rad, xc = 7 rad, xr = 10 rad
FIG54_RUNS = ((5.0, 1.0), (1.0, 1.0), (1.0, 0.5))
#: simulated time of each run (s): each settles to 1e-4 of its force (the thesis shows 5 s)
FIG54_DURATIONS = {(5.0, 1.0): 2.5, (1.0, 1.0): 4.0, (1.0, 0.5): 3.0}
FIG54_k, FIG54_xc, FIG54_xr = 5.0, 7.0, 10.0
_FIG54 = "Henriksson 2000, eqs. (5.5)-(5.6), Fig 5.4 (K = 5: x_inf = 8.5 rad, F_inf = 7.5 N)"


class ArmOneAxisStudy:
    """Fig 5.4 along the board's normal: the equilibria (5.5)-(5.6) in r-units and N."""

    name = "arm-one-axis"
    title = "Fig 5.4 reduced to one axis of the arm: the equilibria (5.5)-(5.6) at the board"
    source = "Henriksson 2000, eqs. (5.5)-(5.6), Fig 5.4; forcekit.multibody"
    commands = COMMANDS

    def __init__(self, *, r_m: float = 0.01, runs=FIG54_RUNS, duration_s: float | None = None,
                 force_gain: float = 0.0, Ti_s: float = float("inf"), lateral_K: float = 2000.0,
                 lateral_D: float = 400.0, joint_friction_Nm: float = 0.0) -> None:
        self.r_m, self.runs, self.duration_s = r_m, tuple(runs), duration_s
        self.force_gain, self.Ti_s, self.lateral_K, self.lateral_D = force_gain, Ti_s, lateral_K, lateral_D
        self.joint_friction_Nm = joint_friction_Nm
        self.run_count = len(self.runs)

    def run(self, progress: Callable[[int], Any] | None = None) -> ScenarioOutcome:
        r = self.r_m
        assumption = (f"the thesis' joint-1 numbers carried to the arm's tool along the untilted board's "
                      f"normal by r = {100 * r:g} cm per motor radian: xc = 7 r, xr = 10 r, K = K'/r, "
                      f"k = 5/r N/m, D = D'/r N s/m (K', D' of Fig 5.4), forces in N unscaled; the arm "
                      f"(joint friction {self.joint_friction_Nm:g} N m: Fig 5.4's model (4.7) has none), "
                      f"the board on its spring, force gain Kc = {self.force_gain:g} and the stiff hold in "
                      "the board's plane are this study's")
        checks, shown, finals = [], [], []
        for K, D in self.runs:
            duration = self.duration_s if self.duration_s is not None else FIG54_DURATIONS.get((K, D), 4.0)
            res = one_axis_run(r, K, D, FIG54_k, FIG54_xc, FIG54_xr, duration=duration,
                               force_gain=self.force_gain, Ti_s=self.Ti_s, lateral_K=self.lateral_K,
                               lateral_D=self.lateral_D, joint_friction_Nm=self.joint_friction_Nm)
            x_pred, F_pred = impedance_equilibrium(K, FIG54_k, FIG54_xr, FIG54_xc)
            x, F = res.final()
            label = f"K = {K:g}, D = {D:g} (thesis units)"
            printed = (K, D) == (5.0, 1.0)
            src = _FIG54 if printed else "Henriksson 2000, eqs. (5.5)-(5.6) (prediction; Fig 5.4's run)"
            checks += [
                # 0.001 r = 10 um: MuJoCo's contact penetration, as for multibody-2d
                _check(f"x_inf ({label})", self.name, "final travel along the normal / r", x, x_pred,
                       {"atol": 1e-3}, abs(x - x_pred) <= 1e-3, src, label, unit="r",
                       status="assumption", assumption=assumption),
                _check(f"F_inf ({label})", self.name, "final contact force", F, F_pred, {"rtol": 1e-3},
                       abs(F - F_pred) <= 1e-3 * abs(F_pred), src, label, unit="N",
                       status="assumption", assumption=assumption),
            ]
            shown.append((label, res.t, res.x, res.force, float(x_pred), float(F_pred)))
            finals.append((label, x, F, float(x_pred), float(F_pred)))
            if progress is not None:
                progress(1)
        notes = (f"The untilted board (k = {FIG54_k / r:g} N/m on its spring) 7 r in front of the tool at "
                 f"the home pose; CartesianImpedance with K'/r along the normal and {self.lateral_K:g} N/m "
                 f"in the board's plane, reference 10 r along the normal, from rest ("
                 + ", ".join(f"{t[-1]:g} s" for _, t, *_ in shown) + "), "
                 f"force gain Kc = {self.force_gain:g}: (5.5)-(5.6) hold whatever Kc at the final "
                 "equilibrium, but the integral of (5.4) winds up during the approach in free space "
                 "(no force, f_imp > 0) and unwinds with a time constant of about Ti/Kc (100 s for "
                 "the thesis' Kc = 0.02, Ti = 2 s: 0.2 % of force left after 5 s). Without joint friction, "
                 "as in Fig 5.4's model; the arm's default friction (0.5, 0.5, 0.2 N m) would stop the "
                 "tool within friction's deadband short of (5.6) (sec. 7.2). Final values (mean of the "
                 "last 0.1 s): " + "; ".join(f"{lab}: x = {x:.5f} r vs {xp:.4f}, F = {F:.5f} N vs {Fp:.4f}"
                                            for lab, x, F, xp, Fp in finals) + ".")
        figure = FigureSpec(self.name, "arm-one-axis", {"runs": shown, "xc": FIG54_xc, "r_m": r})
        return ScenarioOutcome(self.name, self.title, self.source, (), tuple(checks), (figure,),
                               notes=notes)
