"""Passivity of every built-in law at the thesis' parameters (registered as ``passivity``).

For each law, closed around the joint (4.7) as :func:`forcekit.analysis.contact_loop`
builds it, the driving-point admittance ``Y(s)`` from the force on the arm to the
arm velocity is decided by the refined frequency sweep and by the positive-real
(KYP) LMI (:func:`forcekit.analysis.passivity`); the two must agree (a check
each).  When not passive, the witness environment (a mass or spring with a
damper, built from the violating frequency) is checked to destabilise the loop in
simulation.  Two readings of the contact: the thesis' analysis model (the force
reaches the controller only, lever arm 0) and the force also on the arm through
the estimated IRB2000 lever arm.

References
----------
J. E. Colgate and N. Hogan, "Robust control of dynamically interacting systems",
*Int. J. Control* 48(1):65-88, 1988.  H. K. Khalil, *Nonlinear Systems*, 3rd
ed., 2002, Lemmas 6.2-6.3.  Henriksson 2000, eqs. (5.8)-(5.9), (6.8)-(6.10),
Figs 5.4, 5.6, 6.3, 6.4, 6.7, 6.9.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..models import TwoMassJoint, irb2000_joint1
from ._figure_specs import FigureSpec
from ._scenario import CheckResult
from ._stability import StabilityOutcome

__all__ = ["PassivityStudy", "thesis_laws"]


def thesis_laws(model: TwoMassJoint) -> dict[str, tuple[Any, float, float]]:
    """label -> (law, surface xc (rad), reference): every built-in law at the thesis' parameters."""
    from ..control import (DirectForceController, ImpedanceController, ObserverComplianceController,
                           ObserverDirectForceController, ObserverImpedanceController, butterworth_observer,
                           lqr_design)

    observer = butterworth_observer(model, 110)
    return {
        "P impedance (5.8)": (ImpedanceController(K=5, D=1, Kc=0.02, Ti=math.inf, velocity="true"), 7.0, 10.0),
        "PI impedance (5.9)": (ImpedanceController(K=5, D=1, Kc=0.02, Ti=2.0, velocity="true"), 7.0, 10.0),
        "PI impedance, filtered derivative (Fig 5.4)": (ImpedanceController(K=5, D=1, Kc=0.02, Ti=2.0), 7.0, 10.0),
        "direct force (Fig 5.6)": (DirectForceController(force_gain=0.2, force_integral_time=0.1,
                                                         position_gain=1.0, velocity_gain=0.05), 7.0, 6.0),
        "observer impedance K = 15 (Fig 6.3)": (
            ObserverImpedanceController(lqr_design(model, 15, 1, 1000), observer), -3.0, 0.0),
        "observer impedance K = 40 (Figs 6.2, 6.4)": (
            ObserverImpedanceController(lqr_design(model, 40, 1, 1000), observer), -3.0, 0.0),
        "observer compliance K = 5 (Fig 6.7)": (
            ObserverComplianceController(lqr_design(model, 5, 1, 1000), observer), -3.0, 0.0),
        "observer direct force K = 40 (Fig 6.9)": (
            ObserverDirectForceController(lqr_design(model, 40, 1, 1000), observer), -3.0, 6.0),
    }


@dataclass(frozen=True)
class PassivityStudy:
    """Sweep vs LMI on every built-in law, the verdicts, margins and witnesses.

    Parameters
    ----------
    lever_arms : tuple of float
        The contact's lever arms (m): 0, the thesis' analysis model, and the
        IRB2000 estimate.
    solver : str
    model : TwoMassJoint
    """

    lever_arms: tuple[float, ...] = (0.0, 0.006)
    solver: str = "CLARABEL"
    model: TwoMassJoint = field(default_factory=irb2000_joint1)
    name: str = "passivity"
    title: str = "Passivity of every built-in law: stable against every passive environment?"
    source: str = ("Colgate and Hogan 1988; Khalil 2002, Lemmas 6.2-6.3; Henriksson 2000, "
                   "eqs. (5.8)-(5.9), (6.8)-(6.10)")
    run_count: int = 16

    def run(self, progress: Callable[[int], Any] | None = None) -> StabilityOutcome:
        from ..analysis import contact_loop, driving_point_admittance, passivity

        checks: list[CheckResult] = []
        rows: list[dict[str, Any]] = []
        curves: list[dict[str, Any]] = []
        w = np.geomspace(1e-2, 1e4, 1500)
        for g in self.lever_arms:
            for label, (law, xc, ref) in thesis_laws(self.model).items():
                loop = contact_loop(law, self.model, surface=xc, reference=ref, lever_arm=g)
                res = passivity(loop, solver=self.solver)
                case = f"{label}, lever arm {g:g} m"
                checks.append(CheckResult(
                    id=f"sweep vs LMI: {case}", scenario=self.name,
                    quantity="the sweep and the positive-real LMI agree (1 = yes); when not passive, their "
                             "margins to 1e-3",
                    value=1.0 if res.agree else 0.0, thesis=1.0, tolerance={"atol": 0.0},
                    passed=bool(res.agree), source="refined frequency sweep of Re Y(jw); KYP LMI "
                    "(Khalil 2002, Lemmas 6.2-6.3), its P verified with NumPy", status="consistency",
                    reason="two computations of the same verdict; the thesis does not analyse passivity"))
                if res.witness is not None:
                    checks.append(CheckResult(
                        id=f"witness destabilises: {case}", scenario=self.name,
                        quantity="growth of the state norm of the attached loop in simulation (solve_ivp)",
                        value=float(res.witness.simulated_growth), thesis=None, tolerance={"min": 100.0},
                        passed=bool(res.witness.confirmed),
                        source="Colgate and Hogan 1988: a non-passive port is destabilised by some passive "
                               "environment; this one is built from the violating frequency",
                        status="consistency", reason="the witness' eigenvalues confirmed by integration"))
                rows.append({"law": label, "lever_arm": g, "status": res.status, "margin": res.margin,
                             "frequency": res.frequency, "lmi_margin": res.lmi_margin,
                             "witness": res.witness.environment.describe() if res.witness else "",
                             "growth_rate": res.witness.growth_rate if res.witness else math.nan,
                             "reason": res.reason})
                if np.any(loop.force_input):
                    Yw = driving_point_admittance(loop).frequency_response(w)
                    curves.append({"label": case, "w": w, "re": Yw.real, "im": Yw.imag,
                                   "worst": (res.frequency, res.margin), "lever_arm": g})
                if progress is not None:
                    progress(1)
        passive = [f"{r['law']} (lever arm {r['lever_arm']:g} m)" for r in rows if r["status"] == "passive"]
        notes = ("Passive: " + ("; ".join(passive) if passive else "none") + ". "
                 "Where the force only reaches the controller (lever arm 0, the thesis' analysis model) "
                 "Y has relative degree three, torque to arm velocity through the joint's spring, and "
                 "no law with force feedback is passive: each gives energy to the environment near the "
                 "arm's resonance (~141 rad/s), and a stiff enough spring with a damper makes it "
                 "oscillate. The laws "
                 "without force feedback are trivially passive there (the force enters nothing). "
                 "The direct force laws drift in free space (an integrator on the force error): their "
                 "free-space mode on the axis is not seen by Y and is removed before the LMI.")
        return StabilityOutcome(
            name=self.name, title=self.title, source=self.source, runs=(), checks=tuple(checks),
            figures=(FigureSpec(self.name, "passivity", {
                "curves": curves,
                "title": "Driving-point admittance Y(jw) of the built-in laws (Re Y < 0: not passive)"}),),
            notes=notes, rows=tuple(rows), details=None)
