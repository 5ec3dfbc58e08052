"""Observers on the three-joint arm: velocity errors, and the done-when checks re-run per source.

Registered as ``arm-observers``: the push of ``arm-push`` along x with the joint
velocities from the law's observer (an observer on the rigid-body model, the
default), from the true velocities and from the filtered derivative of the
measured angles: the RMS velocity error against the true joint velocities and
the stiffness along x (within 5 %) for each; with the observer, the done-when
checks again (the whole push test within 5 % per axis, the gravity hold below
1 mm in 10 s: the runs of ``arm-push`` and ``arm-gravity-hold``, shared when
both run in one process).  Then the arm with the flexible joints of (4.7): the
observer still assumes rigid joints; its estimate is set against the
motor-side velocity the encoders see, and the stiffness along x against the
commanded one in series with the joint springs.

References
----------
Henriksson 2000, sec. 6.3 (observer-based impedance control), eq. (4.7), Fig 6.3.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from ._arm_runs import PushRun, hold_run, make_arm, measured_stiffness, push_run
from ._arm_studies import (COMMANDS, PUSH_FORCE, PUSH_LEVEL_S, PUSH_RELEASE_S, _ISSUE, _NO_GRAVITY,
                           _check, _pose, push_setup)
from ._figure_specs import FigureSpec
from ._scenario import CheckResult, ScenarioOutcome

__all__ = ["ArmObserversStudy", "SOURCES"]

SOURCES = ("observer", "true", "derivative")


def _until(run: PushRun, t_end: float) -> PushRun:
    """The records of ``run`` up to ``t_end`` (s)."""
    n = int(np.searchsorted(run.t, t_end + 1e-9))
    return PushRun(run.t[:n], run.tool[:n], run.q[:n], run.true_velocity[:n], run.velocity_estimate[:n],
                   run.push[:n], run.reference, run.torque[:n - 1])


def joint_springs(arm) -> np.ndarray:
    """The flexible joints' spring constants (N m/rad): the stiffness of each ``<joint>_spring``
    tendon of (4.7)."""
    import mujoco

    m = arm.model
    ids = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_TENDON, j + "_spring") for j in arm.joints]
    return np.array([m.tendon_stiffness[i] for i in ids])


def series_stiffness(arm, q, K) -> np.ndarray:
    """The tool's stiffness when the law's K acts through joint springs k_j, per axis (N/m):
    1 / diag(K^-1 + J diag(k)^-1 J^T) (the law sees the motor side; the springs add compliance)."""
    kin = make_arm("rigid").kinematics()
    kin.update(np.asarray(q, float))
    J = np.asarray(kin.jacobian)[:3]
    C = np.diag(1.0 / np.asarray(K, float)) + J @ np.diag(1.0 / joint_springs(arm)) @ J.T
    return 1.0 / np.diag(C)


class ArmObserversStudy:
    """The velocity sources side by side on the push along x; the done-when checks with observers."""

    name = "arm-observers"
    title = "Observers on the three-joint arm: velocity errors, and the push and hold checks per source"
    source = "Henriksson 2000, sec. 6.3, eq. (4.7); forcekit issue: force control of whole arms"
    commands = COMMANDS

    def __init__(self, *, hold_s: float = 10.0, level_s: float = PUSH_LEVEL_S,
                 release_s: float = PUSH_RELEASE_S, sources=SOURCES, flexible: bool = True,
                 full_push: bool = True) -> None:
        self.hold_s, self.level_s, self.release_s = hold_s, level_s, release_s
        self.sources, self.flexible, self.full_push = tuple(sources), flexible, full_push
        self.run_count = len(self.sources) + int(flexible) + 1 + int(full_push)

    def _push(self, kind: str, velocity: str, axes=(0,)):
        q0, K, D, _ = push_setup()
        if axes == (0,) and self.full_push and kind == "rigid" and velocity == "observer":
            # the whole test's first push is this one (the same schedule up to its release's end,
            # a deterministic run): its first part, so that the run is made once
            run, windows = push_run(kind, q0, K, D, PUSH_FORCE, self.level_s, self.release_s, velocity)
            return _until(run, windows[0][2]), windows[:1], K, PUSH_FORCE
        run, windows = push_run(kind, q0, K, D, PUSH_FORCE, self.level_s, self.release_s, velocity,
                                tuple(axes))
        return run, windows, K, PUSH_FORCE

    def _tick(self, progress, n: int = 1) -> None:
        if progress is not None:
            progress(n)

    def run(self, progress: Callable[[int], Any] | None = None) -> ScenarioOutcome:
        checks: list[CheckResult] = []
        rows = []
        for source in self.sources:
            run, windows, K, F = self._push("rigid", source)
            k_x = float(measured_stiffness(run, F, windows)[0][0])
            label = f"velocity: {source}"
            checks.append(_check(
                f"stiffness x ({label})", self.name, "steady-state dF/dx along x (push along x)", k_x,
                K[0], {"rtol": 0.05}, abs(k_x / K[0] - 1) <= 0.05, _ISSUE, label, unit="N/m",
                status="consistency", reason="the commanded stiffness of the arm's own law, with this "
                "velocity source"))
            rows.append((source, run.velocity_rms_error, k_x, run))
            self._tick(progress)
        by = {r[0]: r for r in rows}
        if "true" in by:
            checks.append(_check(
                "true velocities are exact", self.name, "RMS velocity error, velocity: true",
                by["true"][1], None, {"bound": 1e-12}, by["true"][1] <= 1e-12,
                "the law reads the true state", "velocity: true", unit="rad/s", status="consistency",
                reason="the baseline of the comparison: the law's velocity is the simulation's"))
        if "observer" in by and "derivative" in by:
            ratio = by["observer"][1] / by["derivative"][1]
            checks.append(_check(
                "observer beats the filtered derivative", self.name,
                "RMS velocity error, observer / filtered derivative", ratio, None, {"bound": 1.0},
                ratio <= 1.0, "Henriksson 2000, sec. 6.3 (Fig 6.3 against Fig 5.5)", "push along x",
                status="consistency", reason="the thesis' case for observers, on the rigid-body model "
                "of the arm (no quantisation here: the derivative's error is its filter's lag)"))
        # the done-when checks with the observer (the default): arm-push's and arm-gravity-hold's runs
        hold = hold_run("rigid", _pose((0.0, 0.0, 0.0)), self.hold_s)
        checks.append(_check(
            "drift (velocity: observer)", self.name, f"max tool drift over {self.hold_s:g} s, K = D = 0",
            1e3 * hold.max_drift, None, {"bound": 1.0}, 1e3 * hold.max_drift <= 1.0, _ISSUE,
            "pose 0, velocity: observer", unit="mm", status="consistency", reason=_NO_GRAVITY))
        self._tick(progress)
        full = None
        if self.full_push:
            run, windows, K, F = self._push("rigid", "observer", (0, 1, 2))
            full = measured_stiffness(run, F, windows)[0]
            worst = float(np.max(np.abs(full / np.asarray(K) - 1.0)))
            checks.append(_check(
                "stiffness x, y, z (velocity: observer)", self.name,
                "largest |K_measured / K - 1| over x, y, z (arm-push's test)", worst, None,
                {"bound": 0.05}, worst <= 0.05, _ISSUE, "velocity: observer", status="consistency",
                reason="the commanded stiffness of the arm's own law, with its default velocity source"))
            self._tick(progress)
        flex = None
        if self.flexible:
            arm = make_arm("flexible")
            run, windows, K, F = self._push("flexible", "observer")
            k_x = float(measured_stiffness(run, F, windows)[0][0])
            k_series = float(series_stiffness(arm, _pose((0.0, 0.0, 0.0)), K)[0])
            flex = (run.velocity_rms_error, k_x, k_series, run)
            checks.append(_check(
                "flexible joints: stiffness x (observer on the rigid model)", self.name,
                "steady-state dF/dx along x, against K in series with the joint springs", k_x, k_series,
                {"rtol": 0.05}, abs(k_x / k_series - 1) <= 0.05, "eq. (4.7): the law acts on the motor "
                "side; the springs k_j add J k^-1 J^T of compliance at the tool", "flexible joints (4.7)",
                unit="N/m", status="consistency", reason="the law and its observer assume rigid joints; "
                "the encoders read the motor side"))
            self._tick(progress)
        notes = ("Push along x (arm-push's K, D, 5 N then 10 N, released) per velocity source; RMS error "
                 "of the law's joint-velocity estimate against the true joint velocities (all joints, all "
                 "samples) and the stiffness along x: "
                 + "; ".join(f"{s}: {e:.3g} rad/s, {k:.1f} N/m" for s, e, k, _ in rows)
                 + f". With the observer (the default): the hold's drift {1e3 * hold.max_drift:.3g} mm in "
                 f"{self.hold_s:g} s (arm-gravity-hold's pose 0)"
                 + ("" if full is None else ", the push test's stiffness ("
                    + ", ".join(f"{k:.1f}" for k in full) + ") N/m against ("
                    + ", ".join(f"{k:g}" for k in push_setup()[1]) + ")") + ".")
        if flex is not None:
            notes += (" Flexible joints ((4.7), irb2000_arm(flexible=True)), the observer on the rigid-body "
                      f"model against the motor-side velocity the encoders see: RMS error {flex[0]:.3g} "
                      f"rad/s; stiffness along x {flex[1]:.1f} N/m: the commanded {push_setup()[1][0]:g} "
                      f"in series with the joint springs predicts {flex[2]:.1f} N/m (the law acts on the "
                      "motor angles, so the springs' deflection is not seen).")
        shown = [(s, r.t, r.true_velocity, r.velocity_estimate, e) for s, e, _, r in rows]
        figure = FigureSpec(self.name, "arm-observers", {
            "runs": shown, "flexible": None if flex is None else
            (flex[3].t, flex[3].true_velocity, flex[3].velocity_estimate, flex[0])})
        return ScenarioOutcome(self.name, self.title, self.source, (), tuple(checks), (figure,),
                               notes=notes)
