"""Fig 6.3 with integral action: the offset of sec. 6.3 removed, and the loop certified.

Registered as the scenario ``integral-fig6.3``.  Sec. 6.3 says of Fig 6.3
(observer-based impedance control (6.8), K = 15, against the screen k = 5 N/rad
at xc = -3 rad, xr = 0) that the stationary values differ from the nominal
x_inf = -0.75 rad, F_inf = 11.25 N of (5.5)-(5.6) "because no integral action
is used".  In the model the cause is explicit: the contact force loads the arm
through the lever arm (0.006 m) and the observer (6.3) lacks that torque.

The study runs the scenario ``fig6.3`` as it is (today's law, the thesis') and,
beside it, the same run with :class:`~forcekit.control.ObserverIntegralImpedanceController`:
the same LQR feedback (K = 15, D = 1, R = 1000), its observer augmented with a
constant load torque on the arm (five Butterworth poles of radius 110 rad/s,
the radius of Appendix B.4) whose estimate the law holds.  Checks:

* the integral-action run ends within 0.5 % of the designed equilibrium
  (5.5)-(5.6), position and force; today's run misses it by more (the contrast
  of sec. 6.3);
* the continuous loop of the new law with the contact spring, as a piecewise
  affine system with the lever arm of the run
  (:func:`~forcekit.analysis.observer_integral_impedance_pwa`), has its
  stationary point at the designed equilibrium and a piecewise-quadratic
  Lyapunov certificate that passes the independent verification.

References
----------
Henriksson 2000, sec. 6.3, Fig 6.3, eqs. (5.5)-(5.6), (6.1)-(6.3), (6.8).
C. D. Johnson, IEEE TAC 16(6), 1971 (disturbance accommodation); G. F. Franklin,
J. D. Powell and M. L. Workman, *Digital Control of Dynamic Systems*, 3rd ed.,
1998, sec. 8.5; M. Johansson, *Piecewise linear control systems*, PhD thesis,
Lund 1999, Thm 4.1 (the certificate).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from ..studies import CheckResult, RunOutcome, ScenarioOutcome, load_scenario
from ._figure_specs import FigureSpec

__all__ = ["IntegralActionStudy", "IntegralActionOutcome"]

NAME = "integral-fig6.3"
NEW_LABEL = "integral action"
TODAY_LABEL = "(6.8)"


@dataclass(frozen=True, eq=False)
class IntegralActionOutcome(ScenarioOutcome):
    """The study's outcome; ``certificate`` is the certificate of the new loop."""

    certificate: Any = None


def _check(id_, quantity, value, thesis, tolerance, passed, source, run="", unit="", **status) -> CheckResult:
    return CheckResult(id_, NAME, quantity, float(value), thesis, tolerance, bool(passed), source, run,
                       unit=unit, **status)


@dataclass(frozen=True)
class IntegralActionStudy:
    """Fig 6.3 with and without integral action (registered as ``integral-fig6.3``).

    Parameters
    ----------
    scenario : str
        The run to redo (``fig6.3``).
    observer_radius : float
        Radius (rad/s) of the load observer's five Butterworth poles (Appendix B.4: 110).
    tolerance : float
        Largest relative distance of the rest from the designed equilibrium (0.005).
    solver : str
        CVXPY solver of the certificate's LMIs.
    """

    scenario: str = "fig6.3"
    observer_radius: float = 110.0
    tolerance: float = 0.005
    solver: str = "CLARABEL"
    name: str = NAME
    title: str = "Fig 6.3 with integral action: a load-torque state in the observer"
    source: str = "Henriksson 2000, sec. 6.3 ('no integral action'), Fig 6.3; eqs. (5.5)-(5.6), (6.8)"
    run_count: int = 2

    def law(self, spec):
        """The integral-action law with the scenario's feedback, period and torque limit."""
        from ..control import ObserverIntegralImpedanceController, load_observer

        today = spec.controller
        observer = load_observer(spec.model, self.observer_radius, Ts=today.Ts)
        return ObserverIntegralImpedanceController(today.feedback, observer, torque_limit=today.torque_limit)

    def run(self, progress: Callable[[int], Any] | None = None) -> IntegralActionOutcome:
        from ..simulation import simulate

        sc = load_scenario(self.scenario)
        today_spec = sc.runs[0]
        law = self.law(today_spec)
        design = dict(today_spec.design or {}, observer=f"load-butterworth:{self.observer_radius:g}")
        new_spec = dataclasses.replace(today_spec, label=NEW_LABEL, controller=law,
                                       controller_type="observer-integral-impedance", design=design)
        xr, xc = float(today_spec.reference.level), float(today_spec.surface.level)
        x_inf, F_inf = law.equilibrium(contact=today_spec.contact, reference=xr, surface=xc)
        runs = []
        for spec, label, predicted in (
                (today_spec, TODAY_LABEL, today_spec.predicted()),
                (new_spec, NEW_LABEL, {"x_inf": x_inf, "F_inf": F_inf,
                                       "designed": "(5.5)-(5.6) with K = (l1 + l3)/c"})):
            result = simulate(spec.world, spec.controller, duration=spec.duration, reference=spec.reference,
                              meta={"scenario": self.name, "run": label, "params": spec.params})
            runs.append(RunOutcome(label, spec.params, result, predicted, controller=spec.controller))
            if progress is not None:
                progress(1)
        today, new = runs
        checks = self._rest_checks(today, new, x_inf, F_inf)
        cert, cert_checks, system = self._certificate(today_spec, law, xr, xc, x_inf)
        checks += cert_checks
        fig = sc.figure(tuple(runs))
        data = dict(fig.data, title=f"Fig 6.3, with integral action (K = {law.stiffness:g}, xc = {xc:g}, "
                                    f"xr = {xr:g})")
        offset = abs(today.result.x[-1, 2] - x_inf) / abs(x_inf)
        notes = (f"Designed equilibrium (5.5)-(5.6): x_inf = {x_inf:.4g} rad, F_inf = {F_inf:.4g} N. "
                 f"Today's law (6.8) rests at x3 = {today.result.x[-1, 2]:.4g} rad, F = "
                 f"{today.result.force[-1]:.4g} N ({100 * offset:.1f} % off: the force on the arm "
                 f"through the lever arm {today_spec.contact.lever_arm:g} m, which its observer lacks). "
                 f"With the load state it rests at x3 = {new.result.x[-1, 2]:.6g} rad, F = "
                 f"{new.result.force[-1]:.6g} N; gain on the load estimate N = {law.load_gain:.4g}, "
                 f"c = {law.c:.4g} Nm/N. Certificate of its loop: {cert.status} "
                 f"({cert.method}, {getattr(cert, 'solve_seconds', math.nan):.2g} s; {system.n} states, "
                 f"{len(system.cells)} cells).")
        return IntegralActionOutcome(self.name, self.title, self.source, tuple(runs), tuple(checks),
                                     (FigureSpec(self.name, "runs", data),), notes=notes, certificate=cert)

    def _rest_checks(self, today, new, x_inf: float, F_inf: float) -> list[CheckResult]:
        tol = self.tolerance
        why = ("the integral-action law extends the thesis (issue: 'observer laws with integral action'); "
               "its rest against the designed values (5.5)-(5.6) that sec. 6.3 says its law misses for "
               "lack of integral action")
        src = "Henriksson 2000, sec. 6.3: nominal x_inf = -0.75 rad, F_inf = 11.25 N from (5.5)-(5.6)"
        x_new, F_new = float(new.result.x[-1, 2]), float(new.result.force[-1])
        x_old = float(today.result.x[-1, 2])
        offset = abs(x_old - x_inf) / abs(x_inf)
        return [
            _check(f"x3 at rest within {100 * tol:g} % of the designed x_inf", "final arm position x3 (rad)",
                   x_new, x_inf, {"rtol": tol}, abs(x_new - x_inf) <= tol * abs(x_inf), src, NEW_LABEL,
                   "rad", status="consistency", reason=why),
            _check(f"F at rest within {100 * tol:g} % of the designed F_inf", "final contact force (N)",
                   F_new, F_inf, {"rtol": tol}, abs(F_new - F_inf) <= tol * abs(F_inf), src, NEW_LABEL,
                   "N", status="consistency", reason=why),
            _check(f"today's law (6.8) misses x_inf by more than {100 * tol:g} %",
                   "|x3 at rest - x_inf| / |x_inf| without integral action", offset, None, {"min": tol},
                   offset > tol, "Henriksson 2000, sec. 6.3: the actual values differ 'because no "
                   "integral action is used'", TODAY_LABEL, "fraction", status="consistency",
                   reason="the contrast: today's law on the same run, its offset shown beside the new one"),
        ]

    def _certificate(self, spec, law, xr: float, xc: float, x_inf: float):
        import numpy as np

        from ..analysis import certify, integral_impedance_loop, observer_integral_impedance_pwa
        from ._map_points import is_certified

        k, g = spec.contact.k, spec.contact.lever_arm
        loop = integral_impedance_loop(spec.model, law.feedback, law.observer, xr=xr, lever_arm=g)
        M, m = loop.cell(k, xc, contact=True)
        x3_rest = float(np.linalg.solve(M, -m)[2])
        system = observer_integral_impedance_pwa(spec.model, law.feedback, law.observer, k=k, xc=xc, xr=xr,
                                                 lever_arm=g)
        cert = certify(system, method="piecewise", solver=self.solver)
        ok = is_certified(cert)
        reason = ("the thesis analyses the law without integral action only (Popov, Fig 6.2): the new "
                  "law's continuous loop with contact, the lever arm of the run included")
        checks = [
            _check("stationary point of the certified loop = designed x_inf",
                   "x3 at the contact cell's stationary point (rad)", x3_rest, x_inf, {"atol": 1e-9},
                   abs(x3_rest - x_inf) <= 1e-9 and x3_rest > xc,
                   "the load state takes up the force's torque on the arm: (5.5)-(5.6) for any lever arm",
                   NEW_LABEL, "rad", status="consistency", reason=reason),
            _check("piecewise-quadratic certificate of the integral-action loop, verified",
                   f"certificate status {cert.status!r}, verification passed (1 = yes)", 1.0 if ok else 0.0,
                   1.0, {"atol": 0.0}, ok, "Johansson 1999, Thm 4.1 (PWLTOOL pqstab), independent "
                   "verification of the returned matrices", NEW_LABEL, status="consistency",
                   reason=reason),
        ]
        return cert, checks, system
