"""The circle on the tilted whiteboard: impedance vs direct, hybrid and parallel force control.

The thesis' showcase (Henriksson 2000, Figs 5.6-5.8): joints 2 and 3 draw a circle
on a slightly tilted screen while joint 1 presses the pen on it; under impedance
control the force wanders as the screen's distance changes along the circle, under
direct force control it stays about constant.  Here in three dimensions, on MuJoCo:
the three-joint IRB2000-shaped arm (:func:`forcekit.multibody.irb2000_arm`) draws a
10 cm circle (radius 0.05 m) in its vertical plane on the whiteboard (spring
k = 5000 N/m along its normal) tilted 0, 5 or 10 degrees, with a 5 N normal-force
reference, under each of four task-space laws, with the joint velocities from the
observer on the rigid-body model (the laws' default) -- twelve studies
``circle-{impedance,direct,hybrid,parallel}-{0,5,10}deg``.

The run: the pen starts ``STANDOFF_M`` off the board at the circle's first point,
approaches along the normal (minimum jerk, ``APPROACH_S``), rests until
``CIRCLE_START_S``, then draws: the circle's rate ramps in over ``RAMP_S`` and one
full turn (``PERIOD_S``) follows, over which every metric is taken (the drawing
window; see :mod:`._circle_metrics`).  Impedance control's reference lies beyond the
board's resting surface by the depth whose nominal force (eq. (5.6) along the
normal) is 5 N at the circle's centre; along the circle that depth changes by
+- r sin(tilt), and so does its force -- the prediction the study checks.  The force
laws' reference circle lies on the resting surface; they make the force themselves.

References
----------
Henriksson 2000, Figs 5.6-5.8, eqs. (5.3)-(5.6), ch. 8 (future work: several
dimensions, hybrid or parallel force/position control); M. H. Raibert and J. J.
Craig, "Hybrid position/force control of manipulators", ASME J. Dyn. Syst. Meas.
Control 103, 1981; S. Chiaverini and L. Sciavicco, "The parallel approach to
force/position control of robotic manipulators", IEEE Trans. Robot. Autom. 9(4), 1993.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from .._core.errors import ParameterError
from ._figure_specs import FigureSpec
from ._scenario import CheckResult, RunOutcome, ScenarioOutcome

__all__ = ["CircleStudy", "CircleRun", "LAWS", "TILTS", "circle_study_name"]

LAWS = ("impedance", "direct", "hybrid", "parallel")
TILTS = (0, 5, 10)
FORCE_REFERENCE_N = 5.0
RADIUS_M = 0.05                    # a 10 cm circle
PERIOD_S = 3.0                     # one turn (the thesis' took ~35 s; the metrics need one turn)
STANDOFF_M = 0.005                 # the pen starts this far off the board
APPROACH_S = 0.4                   # the minimum-jerk approach to the circle's first point
CIRCLE_START_S = 0.8               # the circle starts (after the contact has settled)
RAMP_S = 0.5                       # its rate ramps in over this
WINDOW_START_S = CIRCLE_START_S + RAMP_S
DURATION_S = WINDOW_START_S + PERIOD_S    # exactly one turn in the drawing window

#: the done-when of the issue (hybrid at 5 degrees) and the impedance prediction's tolerance
FORCE_RMS_FRACTION = 0.05
TANGENTIAL_RMS_M = 0.002
PREDICTION_TOLERANCE = 0.10

_TITLES = {"impedance": "Cartesian impedance with force feedback", "direct": "direct force control",
           "hybrid": "hybrid force/position control", "parallel": "parallel force/position control"}
_SOURCE = "Henriksson 2000, Figs 5.6-5.8 and ch. 8 (the tilted screen; force control in several dimensions)"
_THREE_D = ("the thesis' tilted screen (Figs 5.6-5.8) carried to a three-joint arm on MuJoCo: the arm, "
            "the board on its spring (k = 5000 N/m), the 10 cm circle in 3 s and the gains are this "
            "study's; the thesis shows the curves, not these numbers")


def circle_study_name(law: str, tilt_deg: int) -> str:
    """``circle-{law}-{tilt}deg``."""
    return f"circle-{law}-{tilt_deg:d}deg"


@dataclass(frozen=True, eq=False)
class CircleRun:
    """A run spec ``forcekit run`` can serve: the law, its duration and a fresh backend.

    ``reference`` is 0.0: the task laws read their own trajectory and force reference.
    """

    label: str
    controller: Any
    duration: float
    arm: Any
    q0: np.ndarray
    reference: float = 0.0

    def backend(self) -> Any:
        """A fresh :class:`~forcekit.multibody.MujocoArm` of the study's arm and board, at the start pose."""
        from ..multibody import MujocoArm

        return MujocoArm(self.arm, q0=self.q0)


class CircleStudy:
    """One law drawing the circle on the board tilted ``tilt_deg`` degrees (see the module).

    Parameters
    ----------
    law : {"impedance", "direct", "hybrid", "parallel"}
    tilt_deg : {0, 5, 10}
    """

    commands = ("reproduce", "simulate", "run")
    run_count = 1

    def __init__(self, law: str = "hybrid", tilt_deg: int = 5) -> None:
        if law not in LAWS:
            raise ParameterError(f"law = {law!r}: expected one of {', '.join(LAWS)}")
        if tilt_deg not in TILTS or isinstance(tilt_deg, bool):
            raise ParameterError(f"tilt_deg = {tilt_deg!r}: expected one of {', '.join(map(str, TILTS))}")
        self.law, self.tilt_deg = law, int(tilt_deg)
        self.name = circle_study_name(law, self.tilt_deg)
        self.title = circle_title(law, self.tilt_deg)
        self.source = _SOURCE

    def __repr__(self) -> str:
        return f"CircleStudy(law={self.law!r}, tilt_deg={self.tilt_deg})"

    # --- the set-up --------------------------------------------------------------------------

    @functools.cached_property
    def setup(self) -> dict[str, Any]:
        """The arm, the board, the trajectory, the law and the start pose (built once)."""
        from ._circle_setup import build_setup

        return build_setup(self.law, self.tilt_deg)

    @property
    def runs(self) -> tuple[CircleRun, ...]:
        s = self.setup
        return (CircleRun(self.name, s["law"], DURATION_S, s["arm"], s["q0"]),)

    # --- the run -----------------------------------------------------------------------------

    def run(self, progress: Callable[[int], Any] | None = None) -> ScenarioOutcome:
        from ..multibody import simulate_task
        from ._circle_metrics import circle_metrics

        s = self.setup
        board, trajectory = s["board"], s["trajectory"]
        res = simulate_task(s["arm"], s["law"], duration=DURATION_S, q0=s["q0"])
        impedance = self.law == "impedance"
        metrics, series = circle_metrics(
            t=res.t, tool_position_m=res.tool_position, normal_force_N=res.normal_force,
            reference=trajectory.position, push_direction=board.push_direction, depth=board.depth,
            force_reference_N=FORCE_REFERENCE_N, window_start_s=WINDOW_START_S,
            velocity_estimate_rad_s=res.velocity_estimate, true_velocity_rad_s=res.true_velocity,
            impedance_K_N_per_m=s["K_N_per_m"] if impedance else None,
            board_stiffness_N_per_m=board.stiffness_N_per_m if impedance else None)
        metrics["tilt_deg"] = float(self.tilt_deg)
        if progress is not None:
            progress(1)
        run = RunOutcome(self.name, dict(s["params"]), res, None, controller=s["law"], metrics=metrics)
        checks = tuple(self._checks(metrics))
        return ScenarioOutcome(self.name, self.title, self.source, (run,), checks,
                               (self._figure(res, series, s),), notes=self._notes(metrics, s))

    # --- checks -------------------------------------------------------------------------------

    def _check(self, id: str, quantity: str, value: float, tolerance: dict, unit: str, *,
               thesis: float | None = None, source: str = _SOURCE, status: str = "assumption",
               reason: str = "") -> CheckResult:
        from ._scenario import within_tolerance

        assumption = _THREE_D if status == "assumption" else ""
        return CheckResult(id, self.name, quantity, float(value), thesis, tolerance,
                           within_tolerance(float(value), thesis, tolerance), source, self.name,
                           after=WINDOW_START_S, unit=unit, status=status, assumption=assumption,
                           reason=reason)

    def _checks(self, m: dict[str, float]) -> list[CheckResult]:
        law, tilt = self.law, self.tilt_deg
        label = f"{law}, {tilt} deg"
        checks: list[CheckResult] = []
        if law == "impedance":
            checks.append(self._check(
                f"force follows the impedance's prediction ({label})",
                "max |F_n - F_pred| / mean F_pred over the drawing", m["impedance_force_prediction_error"],
                {"bound": PREDICTION_TOLERANCE}, "fraction",
                source="issue 11 done-when; Henriksson 2000, eq. (5.6) along the tilted normal, Fig 5.6"))
            if tilt > 0:
                checks.append(self._check(
                    f"force varies as predicted ({label})",
                    "spread of F_n / spread of F_pred over the drawing",
                    m["normal_force_spread_N"] / m["normal_force_predicted_spread_N"],
                    {"rtol": PREDICTION_TOLERANCE}, "", thesis=1.0,
                    source="Henriksson 2000, Fig 5.6 (impedance control: the force varies along the "
                           "circle on the tilted screen)"))
            else:
                checks.append(self._check(
                    f"force constant on the upright board ({label})",
                    "spread of F_n over the drawing", m["normal_force_spread_N"],
                    {"bound": PREDICTION_TOLERANCE * FORCE_REFERENCE_N}, "N",
                    status="consistency", reason="on an upright board the reference's depth, and so the "
                    "predicted force, is constant along the circle"))
        else:
            hybrid_done_when = law == "hybrid" and tilt == 5
            status = "assumption" if hybrid_done_when else "consistency"
            reason = "" if hybrid_done_when else (
                f"{_TITLES[law]} held to the bounds the issue sets for hybrid control at 5 degrees "
                "(an explicit force loop along the normal: the force about constant, Fig 5.6)")
            src = ("issue 11 done-when (hybrid, 5 deg); Henriksson 2000, Fig 5.6 (direct force control: "
                   "the force about constant)")
            checks.append(self._check(
                f"normal-force RMS error ({label})", "RMS(F_n - 5 N) / 5 N over the drawing",
                m["normal_force_rms_error_fraction"], {"bound": FORCE_RMS_FRACTION}, "fraction",
                source=src, status=status, reason=reason))
            checks.append(self._check(
                f"tangential RMS error ({label})", "RMS distance in the board's plane to the reference",
                m["tangential_rms_error_m"], {"bound": TANGENTIAL_RMS_M}, "m",
                source=src, status=status, reason=reason))
        return checks

    # --- the report ---------------------------------------------------------------------------

    def _notes(self, m: dict[str, float], s: dict[str, Any]) -> str:
        parts = [f"{_TITLES[self.law]} on the board tilted {self.tilt_deg} deg: {s['description']}",
                 f"Over the drawing ({m['window_start_s']:g} to {m['window_end_s']:g} s, one turn): "
                 f"normal force mean {m['normal_force_mean_N']:.3f} N, spread {m['normal_force_spread_N']:.3f} N, "
                 f"RMS error {m['normal_force_rms_error_N']:.4f} N of the {FORCE_REFERENCE_N:g} N reference; "
                 f"tangential RMS error {1e3 * m['tangential_rms_error_m']:.3f} mm "
                 f"(max {1e3 * m['tangential_max_error_m']:.3f} mm)"]
        if "velocity_rms_error_rad_s" in m:
            parts.append(f"observer: joint-velocity RMS error {m['velocity_rms_error_rad_s']:.4f} rad/s "
                         f"against true velocities of RMS {m['velocity_rms_rad_s']:.4f} rad/s")
        if "impedance_force_prediction_error" in m:
            parts.append(f"the quasi-static prediction K_n k/(K_n + k) depth(x_r) (K_n = "
                         f"{m['impedance_normal_stiffness_N_per_m']:g} N/m along the tilted normal, "
                         f"k = {s['board'].stiffness_N_per_m:g} N/m): mean {m['normal_force_predicted_mean_N']:.3f} N, "
                         f"spread {m['normal_force_predicted_spread_N']:.3f} N; the measured force departs "
                         f"from it by at most {100 * m['impedance_force_prediction_error']:.2f} % of its mean "
                         f"(RMS {100 * m['impedance_force_prediction_rms_error']:.2f} %)")
        return "; ".join(parts) + "."

    def _figure(self, res: Any, series: dict[str, np.ndarray], s: dict[str, Any]) -> FigureSpec:
        e1, e2, centre = s["board_axes"]
        p = np.asarray(res.tool_position, dtype=float) - centre
        r = series["reference_position"] - centre
        image, note = s["render"](res)
        return FigureSpec(self.name, "circle", {
            "title": self.title, "law": _TITLES[self.law], "t": series["t"],
            "normal_force": series["normal_force"], "force_reference_N": FORCE_REFERENCE_N,
            "window_start_s": WINDOW_START_S, "tangential_error": series["tangential_error"],
            "drawn_uv": np.column_stack([p @ e1, p @ e2]), "reference_uv": np.column_stack([r @ e1, r @ e2]),
            "predicted_force": series.get("predicted_force"), "image_png": image, "image_note": note})


def circle_title(law: str, tilt_deg: int) -> str:
    """The study's title."""
    return (f"The circle on the whiteboard tilted {tilt_deg} deg: {_TITLES[law]} "
            "(Figs 5.6-5.8 in three dimensions)")


# --- the twelve registered studies (factories named in studies.STUDIES) --------------------------

def _factory(law: str, tilt_deg: int) -> Callable[[], CircleStudy]:
    def make() -> CircleStudy:
        return CircleStudy(law, tilt_deg)
    make.__name__ = f"circle_{law}_{tilt_deg}deg"
    make.__doc__ = f"The study {circle_study_name(law, tilt_deg)!r}."
    return make


for _law in LAWS:
    for _tilt in TILTS:
        globals()[f"circle_{_law}_{_tilt}deg"] = _factory(_law, _tilt)
        __all__.append(f"circle_{_law}_{_tilt}deg")
