"""Observers on the three-joint arm: velocity errors, and the done-when checks re-run per source.

Registered as ``arm-observers``: the push test of ``arm-push`` and the gravity
hold of ``arm-gravity-hold`` with the joint velocities from the law's observer
(an observer on the rigid-body model, the default), from the true velocities
and from the filtered derivative of the measured angles: the RMS velocity error
against the true joint velocities, the stiffness per axis (within 5 %) and the
hold's drift (below 1 mm) for each.  Then the arm with the flexible joints of
(4.7): the observer still assumes rigid joints, its estimate is set against the
motor-side velocity the encoders see, and the push test's stiffness against the
commanded one; reported as they are.

References
----------
Henriksson 2000, sec. 6.3 (observer-based impedance control), eq. (4.7), Fig 6.3.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from ._arm_runs import AXES, hold_run, measured_stiffness, push_run
from ._arm_studies import COMMANDS, _ISSUE, _NO_GRAVITY, _check, _pose, push_setup
from ._figure_specs import FigureSpec
from ._scenario import CheckResult, ScenarioOutcome

__all__ = ["ArmObserversStudy", "SOURCES"]

SOURCES = ("observer", "true", "derivative")


class ArmObserversStudy:
    """The velocity sources side by side on the push test and the gravity hold."""

    name = "arm-observers"
    title = "Observers on the three-joint arm: velocity errors, and the push and hold checks per source"
    source = "Henriksson 2000, sec. 6.3, eq. (4.7); forcekit issue: force control of whole arms"
    commands = COMMANDS

    def __init__(self, *, hold_s: float = 10.0, level_s: float = 1.0, release_s: float = 1.2,
                 sources=SOURCES, flexible: bool = True) -> None:
        self.hold_s, self.level_s, self.release_s = hold_s, level_s, release_s
        self.sources, self.flexible = tuple(sources), flexible
        self.run_count = 2 * len(self.sources) + int(flexible)

    def _push(self, kind: str, velocity: str):
        from ._arm_studies import PUSH_FORCE

        q0, K, D, _ = push_setup()
        run, windows = push_run(kind, q0, K, D, PUSH_FORCE, self.level_s, self.release_s, velocity)
        return run, windows, K, PUSH_FORCE

    def run(self, progress: Callable[[int], Any] | None = None) -> ScenarioOutcome:
        checks: list[CheckResult] = []
        rows = []
        for source in self.sources:
            run, windows, K, F = self._push("rigid", source)
            per_axis = measured_stiffness(run, F, windows)[0]
            hold = hold_run("rigid", _pose((0.0, 0.0, 0.0)), self.hold_s, velocity=source)
            label = f"velocity: {source}"
            for a, axis in enumerate(AXES):
                err = abs(per_axis[a] - K[a]) / K[a]
                checks.append(_check(
                    f"stiffness {axis} ({label})", self.name, f"steady-state dF/dx along {axis}",
                    per_axis[a], K[a], {"rtol": 0.05}, err <= 0.05, _ISSUE, label, unit="N/m",
                    status="consistency", reason="the commanded stiffness of the arm's own law, "
                    "with this velocity source"))
            checks.append(_check(
                f"drift ({label})", self.name, f"max tool drift over {self.hold_s:g} s, K = D = 0",
                1e3 * hold.max_drift, None, {"bound": 1.0}, 1e3 * hold.max_drift < 1.0, _ISSUE,
                label, unit="mm", status="consistency", reason=_NO_GRAVITY))
            rows.append((source, run.velocity_rms_error, hold.velocity_rms_error,
                         tuple(float(k) for k in per_axis), hold.max_drift, run))
            if progress is not None:
                progress(2)
        by = {r[0]: r for r in rows}
        if "true" in by:
            checks.append(_check(
                "true velocities are exact", self.name, "RMS velocity error, velocity: true (push)",
                by["true"][1], None, {"bound": 1e-12}, by["true"][1] <= 1e-12,
                "the law reads the true state", "velocity: true", unit="rad/s", status="consistency",
                reason="the baseline of the comparison: the law's velocity is the simulation's"))
        if "observer" in by and "derivative" in by:
            ratio = by["observer"][1] / by["derivative"][1]
            checks.append(_check(
                "observer beats the filtered derivative", self.name,
                "RMS velocity error, observer / filtered derivative (push)", ratio, None, {"bound": 1.0},
                ratio < 1.0, "Henriksson 2000, sec. 6.3 (Fig 6.3 against Fig 5.5)", "push test",
                status="consistency", reason="the thesis' case for observers, on the rigid-body model "
                "of the arm (no quantisation here: the derivative's error is its filter's lag)"))
        flex = None
        if self.flexible:
            run, windows, K, F = self._push("flexible", "observer")
            per_axis = measured_stiffness(run, F, windows)[0]
            flex = (run.velocity_rms_error, tuple(float(k) for k in per_axis), run)
            worst = float(np.max(np.abs(per_axis / np.asarray(K) - 1.0)))
            checks.append(_check(
                "flexible joints: stiffness within 5 % (observer on the rigid model)", self.name,
                "largest |K_measured / K - 1| over x, y, z", worst, None, {"bound": 0.05},
                worst <= 0.05, _ISSUE, "flexible joints (4.7)", status="consistency",
                reason="the law and its observer assume rigid joints; the encoders read the motor side"))
            if progress is not None:
                progress(1)
        notes = ("Push test (arm-push's K, D and pushes) and gravity hold (pose 0, K = D = 0) per "
                 "velocity source; RMS error of the law's joint-velocity estimate against the true "
                 "joint velocities (all joints, all samples): "
                 + "; ".join(f"{s}: push {ep:.3g} rad/s, hold {eh:.3g} rad/s, stiffness ("
                             + ", ".join(f"{k:.1f}" for k in ks) + f") N/m, drift {1e3 * d:.3g} mm"
                             for s, ep, eh, ks, d, _ in rows) + ".")
        if flex is not None:
            notes += (" Flexible joints ((4.7), irb2000_arm(flexible=True)), observer on the rigid-body "
                      f"model against the motor-side velocity: RMS error {flex[0]:.3g} rad/s; stiffness ("
                      + ", ".join(f"{k:.1f}" for k in flex[1]) + ") N/m against the commanded ("
                      + ", ".join(f"{k:g}" for k in push_setup()[1]) + ").")
        shown = [(s, r.t, r.true_velocity, r.velocity_estimate, ep) for s, ep, _, _, _, r in rows]
        figure = FigureSpec(self.name, "arm-observers", {
            "runs": shown, "flexible": None if flex is None else
            (flex[2].t, flex[2].true_velocity, flex[2].velocity_estimate, flex[0])})
        return ScenarioOutcome(self.name, self.title, self.source, (), tuple(checks), (figure,),
                               notes=notes)
