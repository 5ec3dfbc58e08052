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
  Lyapunov certificate that passes the independent verification;
* robust (:func:`~forcekit.analysis.max_certified_k`): the largest certified
  stiffness range ``[k_min, kmax]`` holding the run's k, one Lyapunov function
  of the normalised loop (:func:`~forcekit.analysis.contact_loop`) for the
  whole range, below the contact cell's Hurwitz limit; with the lever arm of
  the run and with lever arm 0 (the thesis' analysis model);
* passivity (:func:`~forcekit.analysis.passivity`): the frequency sweep and the
  positive-real LMI agree on the verdict, and when the loop is not passive the
  witness environment built from the violating frequency destabilises it in
  simulation; both lever arms;
* the sampled loop as it runs (Ts = 5 ms): with the run's lever arm the force
  acts on the arm between the samples and the sample-to-sample map is not
  piecewise affine, so :func:`~forcekit.analysis.certify_sampled_law` answers
  'not certified' with that reason (a check that the refusal is given, and
  why); with lever arm 0 the discrete PWA loop
  (:func:`~forcekit.analysis.sampled_contact_loop`) is certified at the run's k
  and over its certified range ``[k_min, kmax]``
  (:func:`~forcekit.analysis.sampled_k_limit`) below the spectral-radius limit,
  and the implemented law, simulated against the measuring-only contact from
  the run's start, settles at k and at that kmax.

Every certificate and verdict is also a row of :meth:`IntegralActionOutcome.table`.

References
----------
Henriksson 2000, sec. 6.3, Fig 6.3, eqs. (5.5)-(5.6), (6.1)-(6.3), (6.8).
C. D. Johnson, IEEE TAC 16(6), 1971 (disturbance accommodation); G. F. Franklin,
J. D. Powell and M. L. Workman, *Digital Control of Dynamic Systems*, 3rd ed.,
1998, sec. 8.5; M. Johansson, *Piecewise linear control systems*, PhD thesis,
Lund 1999, Thm 4.1 (the certificate); S. Boyd et al., *Linear Matrix Inequalities
in System and Control Theory*, SIAM 1994, sec. 5.1 (the robust certificate over the
stiffness range); J. E. Colgate and N. Hogan, "Robust control of dynamically
interacting systems", Int. J. Control 48(1), 1988 (passivity); G. Ferrari-Trecate,
F. A. Cuzzola, D. Mignone and M. Morari, "Analysis of discrete-time piecewise affine
and hybrid systems", Automatica 38(12), 2002 (the sampled certificate).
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
    """The study's outcome; ``certificate`` is the certificate of the new loop, ``rows`` the
    table of every certificate and verdict of it (continuous, robust, passivity, sampled), ``details``
    the computed objects by kind: ``robust`` and ``passivity`` map a lever arm to its
    :class:`~forcekit.analysis.KSearch` / :class:`~forcekit.analysis.PassivityResult`; ``sampled``
    holds ``refused`` (run's lever arm), ``at_k`` and ``range`` (lever arm 0)."""

    certificate: Any = None
    rows: tuple[dict[str, Any], ...] = ()
    details: Any = None

    def table(self) -> list[dict[str, Any]]:
        return [dict(r) for r in self.rows]


def _check(id_, quantity, value, thesis, tolerance, passed, source, run="", unit="", **status) -> CheckResult:
    return CheckResult(id_, NAME, quantity, float(value), thesis, tolerance, bool(passed), source, run,
                       unit=unit, **status)


def _finite(x) -> float | None:
    return None if x is None or not math.isfinite(float(x)) else float(x)


def _row(certificate: str, lever_arm: float, status: str, *, k: float | None = None, k_range=None,
         limit: float | None = None, limit_kind: str = "", reason: str = "", **extra) -> dict[str, Any]:
    """One row of the table: which certificate, for which lever arm, its verdict and range."""
    return {"certificate": certificate, "lever_arm": float(lever_arm), "status": status, "k": k,
            "k_range": k_range, "limit": _finite(limit), "limit_kind": limit_kind, "reason": reason,
            **{key: (_finite(val) if isinstance(val, float) else val) for key, val in extra.items()}}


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
    k_min : float
        Lower end of the certified stiffness ranges (N/rad).
    k_rtol : float
        Relative width of the brackets of the ranges' kmax (coarse: each step is an LMI search).
    sampled_k_max : float
        Largest kmax the sampled range search tries (N/rad).
    settle : float
        A simulated run settles if the arm stays within ``settle * |d|`` of its rest point
        over the last 10 % of the run (d the rest point's distance to the surface).
    """

    scenario: str = "fig6.3"
    observer_radius: float = 110.0
    tolerance: float = 0.005
    solver: str = "CLARABEL"
    k_min: float = 1.0
    k_rtol: float = 0.5
    sampled_k_max: float = 5000.0
    settle: float = 1e-3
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
        rows = [_row("continuous PWQ at k", today_spec.contact.lever_arm, cert.status, k=today_spec.contact.k,
                     reason=getattr(cert, "reason", "") or cert.status)]
        summary, details = [], {}
        for kind, part in (("robust", self._robust), ("passivity", self._passivity),
                           ("sampled", self._sampled)):
            part_checks, part_rows, text, details[kind] = part(today_spec, law, xr, xc)
            checks += part_checks
            rows += part_rows
            summary.append(text)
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
                 f"{len(system.cells)} cells). " + " ".join(summary))
        return IntegralActionOutcome(self.name, self.title, self.source, tuple(runs), tuple(checks),
                                     (FigureSpec(self.name, "runs", data),), notes=notes, certificate=cert,
                                     rows=tuple(rows), details=details)

    def lever_arms(self, spec) -> tuple[float, ...]:
        """The run's lever arm and 0 (the thesis' analysis model), once each."""
        g = float(spec.contact.lever_arm)
        return (g, 0.0) if g > 0 else (0.0,)

    def _robust(self, spec, law, xr: float, xc: float):
        """The largest certified [k_min, kmax] (one V for the range) beside the Hurwitz limit."""
        from ..analysis import contact_loop, max_certified_k

        k, checks, rows, text, found = spec.contact.k, [], [], [], {}
        for g in self.lever_arms(spec):
            loop = contact_loop(law, spec.model, surface=xc, reference=xr, lever_arm=g)
            # refine=0 and a coarse bracket keep the bisection to a few seconds
            search = max_certified_k(loop, self.k_min, refine=0, rel_tol=self.k_rtol, solver=self.solver)
            found[g] = search
            cert = search.certificate
            kmax, limit = float(search.k_max), float(search.hurwitz_limit)
            ok = bool(math.isfinite(kmax) and cert.certified and cert.verification is not None
                      and cert.verification.passed and self.k_min <= k <= kmax < limit)
            checks.append(_check(
                f"robust PWQ certificate over [{self.k_min:g}, kmax] holding k = {k:g}, lever arm {g:g} m",
                f"largest kmax (N/rad) with one verified Lyapunov function for every k in "
                f"[{self.k_min:g}, kmax] (bracket {100 * self.k_rtol:g} %), between the run's k and the "
                "contact cell's Hurwitz limit", kmax if math.isfinite(kmax) else math.nan,
                None, {"min": float(k), "max": limit}, ok,
                "Johansson 1999, Thm 4.1 at the corners of the stiffness range (Boyd et al. 1994, sec. 5.1); "
                "verified at the corners, inside and on a Hurwitz grid", NEW_LABEL, "N/rad",
                other=f"not certified at kmax = {search.k_failed:.6g} N/rad; Hurwitz limit {limit:.6g} N/rad",
                status="consistency",
                reason=("the integral-action loop certified for every screen stiffness in the range, not one "
                        "wall; a certified kmax must lie below the Hurwitz limit (the rest point is inside "
                        "the contact cell)" + ("" if ok else f": {cert.reason}"))))
            rows.append(_row("robust PWQ, continuous", g, "certified" if ok else cert.status, k=k,
                             k_range=[self.k_min, kmax if math.isfinite(kmax) else None],
                             limit=limit, limit_kind="contact cell Hurwitz",
                             reason=f"not certified at kmax = {search.k_failed:.6g} N/rad ({search.solves} "
                                    f"searches); " + cert.reason))
            text.append(f"lever arm {g:g} m: [{self.k_min:g}, {kmax:.4g}] N/rad {cert.status} "
                        f"(Hurwitz limit {limit:.4g})")
        return checks, rows, "Robust PWQ: " + "; ".join(text) + ".", found

    def _passivity(self, spec, law, xr: float, xc: float):
        """Sweep vs LMI on the driving-point admittance; the witness confirmed when not passive."""
        from ..analysis import contact_loop, passivity

        checks, rows, text, found = [], [], [], {}
        src = ("Colgate and Hogan 1988; refined frequency sweep of Re Y(jw) and the positive-real LMI "
               "(Khalil 2002, Lemmas 6.2-6.3), its P verified with NumPy")
        for g in self.lever_arms(spec):
            loop = contact_loop(law, spec.model, surface=xc, reference=xr, lever_arm=g)
            res = found[g] = passivity(loop, solver=self.solver)
            checks.append(_check(
                f"passivity: sweep and LMI agree, lever arm {g:g} m",
                "the sweep and the positive-real LMI give the same verdict (1 = yes); when not passive, "
                "their margins to 1e-3", 1.0 if res.agree else 0.0, 1.0, {"atol": 0.0}, res.agree, src,
                NEW_LABEL, status="consistency",
                reason="two computations of one verdict on the integral-action law; the thesis does not "
                       "analyse passivity"))
            if not res.passive:
                w = res.witness
                checks.append(_check(
                    f"passivity: the witness destabilises the loop, lever arm {g:g} m",
                    "growth of the state norm of the loop attached to the witness environment, in "
                    "simulation (solve_ivp)", w.simulated_growth if w is not None else math.nan, None,
                    {"min": 100.0}, w is not None and w.confirmed,
                    "Colgate and Hogan 1988: a port that is not passive is destabilised by some passive "
                    "environment; this one is built from the violating frequency", NEW_LABEL,
                    status="consistency",
                    reason="not passive: the proof is an environment that makes it oscillate, confirmed by "
                           "integration"))
            rows.append(_row("passivity", g, res.status, reason=res.reason, margin=res.margin,
                             frequency=res.frequency, lmi_margin=res.lmi_margin,
                             witness=res.witness.environment.describe() if res.witness else ""))
            text.append(f"lever arm {g:g} m: {res.status} (min Re Y = {res.margin:.4g} rad/(N s) at "
                        f"{res.frequency:.4g} rad/s)")
        return checks, rows, "Passivity: " + "; ".join(text) + ".", found

    def _sampled(self, spec, law, xr: float, xc: float):
        """The sampled loop: refused with the run's lever arm; certified at k and over a range at 0."""
        from ..analysis import certify_sampled, certify_sampled_law, sampled_contact_loop, sampled_k_limit

        k, g = spec.contact.k, float(spec.contact.lever_arm)
        checks, rows = [], []
        src = ("Ferrari-Trecate et al., Automatica 38(12), 2002 (discrete PWA certificates), the law's "
               "linear part and the ZOH plant")
        text, found = [], {"refused": None}
        if g > 0:
            pushed = certify_sampled_law(law, spec.model, surface=xc, reference=xr, lever_arm=g, k=k,
                                         solver=self.solver)
            found["refused"] = pushed
            refused = bool(not pushed.certified and "not piecewise affine" in pushed.reason)
            checks.append(_check(
                f"sampled loop, lever arm {g:g} m: not certified, with the reason",
                "1 if the sampled certificate is refused because the sampled map is not piecewise affine",
                1.0 if refused else 0.0, 1.0, {"atol": 0.0}, refused, src, NEW_LABEL, status="consistency",
                reason="with the force on the arm the contact switches between the samples: no discrete PWA "
                       "map of the sample states exists, and no certificate is claimed"))
            rows.append(_row("sampled", g, pushed.status, k=k, reason=pushed.reason, Ts=law.Ts))
            text.append(f"lever arm {g:g} m: {pushed.status} (the contact switches between samples)")
        loop = sampled_contact_loop(law, spec.model, surface=xc, reference=xr)
        at_k = certify_sampled(loop, k=k, solver=self.solver)
        checks.append(_check(
            f"sampled loop, lever arm 0: certified at k = {k:g}",
            "sampled certificate found and verified (1 = yes)", 1.0 if at_k.certified else 0.0, 1.0,
            {"atol": 0.0}, at_k.certified, src, NEW_LABEL, status="consistency",
            reason="the continuous certificate kept by the loop as it runs at Ts = "
                   f"{1e3 * law.Ts:g} ms (thesis' analysis model: the force measured, not on the arm)"))
        limit = sampled_k_limit(loop, k_min=self.k_min, k_max=self.sampled_k_max, rtol=self.k_rtol,
                                solver=self.solver, trajectories=4, trajectory_steps=200)
        kmax, spectral = float(limit.certified_kmax), float(limit.spectral_limit)
        ok = bool(math.isfinite(kmax) and limit.certificate is not None and limit.certificate.certified
                  and self.k_min <= k <= kmax < spectral)
        checks.append(_check(
            f"sampled loop, lever arm 0: certified [{self.k_min:g}, kmax] holding k = {k:g}",
            f"largest kmax (N/rad) with one verified V of the sampled loop for every k in "
            f"[{self.k_min:g}, kmax] (bracket {100 * self.k_rtol:g} %), between the run's k and the "
            "spectral-radius limit", kmax, None, {"min": float(k), "max": spectral},
            ok, src, NEW_LABEL, "N/rad", status="consistency",
            reason="a certified kmax must lie below the limit where the discrete contact cell's spectral "
                   "radius reaches 1"))
        settles = self._settles(spec, law, loop, [k] + ([kmax] if math.isfinite(kmax) else []))
        checks.append(_check(
            "sampled loop, lever arm 0: the implemented law settles where certified",
            "1 if the simulated law (measuring-only contact, the run's start and torque limit) settles at "
            "its rest point at k and at the certified kmax", 1.0 if all(settles) else 0.0, 1.0,
            {"atol": 0.0}, bool(settles) and all(settles),
            "forcekit.simulation.simulate of the law against ContactSpring.measuring_only(k)", NEW_LABEL,
            status="consistency", reason="a certificate is a proof: the loop as it runs must converge "
                                         "wherever it is given"))
        rows.append(_row("sampled", 0.0, at_k.status, k=k, k_range=[self.k_min, kmax if math.isfinite(kmax)
                                                                    else None],
                         limit=spectral, limit_kind="sampled contact cell spectral radius 1",
                         reason=at_k.reason, Ts=law.Ts,
                         simulated={f"{kk:.6g}": bool(ok_) for kk, ok_ in
                                    zip([k] + ([kmax] if math.isfinite(kmax) else []), settles)}))
        text.append(f"lever arm 0: {at_k.status} at k, range [{self.k_min:g}, {kmax:.4g}] N/rad (spectral "
                    f"limit {spectral:.4g}), the simulated law settles there: "
                    f"{'yes' if all(settles) else 'no'}")
        found.update(at_k=at_k, range=limit, loop=loop)
        return checks, rows, f"Sampled (Ts = {1e3 * law.Ts:g} ms): " + "; ".join(text) + ".", found

    def _settles(self, spec, law, loop, ks) -> list[bool]:
        """Whether the implemented law settles against the measuring-only contact at each k."""
        import numpy as np

        from .._core.errors import DivergenceError
        from ..models import ContactSpring
        from ..simulation import simulate

        out = []
        for kk in ks:
            world = dataclasses.replace(spec, contact=ContactSpring.measuring_only(k=float(kk))).world
            try:
                run = simulate(world, law, duration=spec.duration, reference=spec.reference,
                               divergence_limit=1e6)
            except DivergenceError:
                out.append(False)
                continue
            rest, d = loop.equilibrium(float(kk))[2], abs(loop.distance(float(kk)))
            tail = run.x[-max(len(run.t) // 10, 1):, 2]
            out.append(bool(np.all(np.isfinite(tail)) and np.abs(tail - rest).max() <= self.settle * d))
        return out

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
