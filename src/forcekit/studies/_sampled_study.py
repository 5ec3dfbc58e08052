"""The sampled loop beside the continuous certificates (registered as ``sampled-loop``).

For each certified loop of the stability studies, the PWQ study's examples (5.8)
(P) and (5.9) (PI) with true velocity, and the observer-based impedance control
(6.8) of ch. 6 (K = 40, D = 1, R = 1000, a Butterworth observer at 110 rad/s),
all against the screen k = 5 N/rad (xc = 7, xr = 10):

* the continuous verdict at k (:func:`forcekit.analysis.certify` of the loop at k)
  and its certified range ``[1, kmax]`` (:func:`forcekit.analysis.max_certified_k`),
  beside the contact cell's Hurwitz limit;
* the sampled loop as it runs at Ts = 5 ms (:func:`forcekit.analysis.sampled_contact_loop`):
  its verdict at k, its certified range ``[1, kmax]``
  (:func:`forcekit.analysis.sampled_k_limit`, one V for the whole range), the
  discrete contact cell's spectral-radius limit, and the stability boundary of the
  implemented loop found by simulation (:func:`forcekit.simulation.simulate` with
  the law and ``ContactSpring.measuring_only(k)``, a log grid in k refined by
  bisection).

Checks: the sampled certificate never claims a k where the simulation diverges
(at the study's k and at every grid point inside the certified range), and the
certified sampled range lies below the simulated boundary.  One more row shows the
simulator's default contact (lever arm 0.006 m): the force acts on the arm between
the samples, the sampled map is not piecewise affine, and the answer is 'not
certified' with that reason.

References
----------
Ferrari-Trecate, Cuzzola, Mignone and Morari, "Analysis of discrete-time
piecewise affine and hybrid systems", Automatica 38(12), 2002; Henriksson 2000,
eqs. (5.8)-(5.9), (6.8), sec. 5.4 and 6.3.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..models import ContactSpring, TwoMassJoint, irb2000_joint1
from ._figure_specs import FigureSpec
from ._scenario import CheckResult, ScenarioOutcome

__all__ = ["SampledLoopStudy", "SampledOutcome"]

_SOURCE = ("Ferrari-Trecate et al., Automatica 38(12), 2002 (discrete PWA certificates); the sampled "
           "loop iterated against forcekit.simulation.simulate")


@dataclass(frozen=True, eq=False)
class SampledOutcome(ScenarioOutcome):
    """The study's outcome: checks, the figure and one table row per loop."""

    rows: tuple[dict[str, Any], ...] = ()

    def table(self) -> list[dict[str, Any]]:
        return [dict(r) for r in self.rows]


def _finite(x: float | None) -> float | None:
    return None if x is None or not math.isfinite(x) else float(x)


@dataclass(frozen=True)
class SampledLoopStudy:
    """The sampled loop's certificates beside the continuous ones (``sampled-loop``).

    Parameters
    ----------
    k, xc, xr : float
        Screen stiffness (N/rad), surface and reference (rad): 5, 7, 10.
    k_min, k_max : float
        The ranges are ``[k_min, kmax]``; simulation and search up to k_max (N/rad).
    duration : float
        Simulated time of each run of the boundary search (s).
    settle : float
        A run converges if the arm stays within ``settle * |d|`` of its rest point over
        the last 10 % of the run (d the rest point's distance to the surface).
    rtol : float
        Relative width of the brackets of the k limits.
    model : TwoMassJoint
        Eq. (4.7).
    include : tuple of int
        Which of :meth:`loops` to study (all three by default).
    """

    k: float = 5.0
    xc: float = 7.0
    xr: float = 10.0
    k_min: float = 1.0
    k_max: float = 5000.0
    duration: float = 20.0
    settle: float = 1e-3
    rtol: float = 0.2
    model: TwoMassJoint = field(default_factory=irb2000_joint1)
    include: tuple[int, ...] = (0, 1, 2)
    name: str = "sampled-loop"
    title: str = "Certificates of the sampled loop beside the continuous ones"
    source: str = ("Henriksson 2000, eqs. (5.8)-(5.9), (6.8); Ferrari-Trecate et al. 2002 "
                   "(discrete piecewise affine systems)")
    run_count: int = 3

    def loops(self) -> list[tuple[str, Any, Any]]:
        """(label, law, continuous ContactLoop) of each certified study's loop."""
        from ..analysis import impedance_contact_loop, observer_contact_loop
        from ..control import ImpedanceController, ObserverImpedanceController, butterworth_observer, lqr_design

        fb = lqr_design(self.model, 40.0, 1.0, 1000.0, 0.01, 0.01)
        ob = butterworth_observer(self.model, Ts=0.005)
        common = dict(xc=self.xc, xr=self.xr)
        return [
            ("(5.9) PI impedance, Kc = 0.02, Ti = 2, K = 5, D = 1",
             ImpedanceController(K=5.0, D=1.0, Kc=0.02, Ti=2.0, velocity="true"),
             impedance_contact_loop(self.model, controller="pi", Kc=0.02, K=5.0, D=1.0, Ti=2.0, **common)),
            ("(5.8) P impedance, Kc = 0.02, K = 5, D = 1",
             ImpedanceController(K=5.0, D=1.0, Kc=0.02, velocity="true"),
             impedance_contact_loop(self.model, controller="p", Kc=0.02, K=5.0, D=1.0, **common)),
            ("(6.8) observer impedance, K = 40, D = 1, R = 1000",
             ObserverImpedanceController(fb, ob), observer_contact_loop(self.model, fb, ob, **common)),
        ]

    def converges(self, law, loop) -> Callable[[np.ndarray], np.ndarray]:
        """Whether the implemented loop (simulated, measuring-only contact) settles, per k."""
        from .._core.errors import DivergenceError
        from ..simulation import simulate

        def one(k: float) -> bool:
            try:
                run = simulate(self.model, law, duration=self.duration, reference=self.xr,
                               contact=ContactSpring.measuring_only(k=float(k)), surface=self.xc,
                               divergence_limit=1e6)
            except DivergenceError:
                return False
            rest, d = loop.equilibrium(float(k))[2], abs(loop.distance(float(k)))
            tail = run.x[-max(len(run.t) // 10, 1):, 2]
            return bool(np.all(np.isfinite(tail)) and np.abs(tail - rest).max() <= self.settle * d)

        return lambda ks: np.array([one(k) for k in np.atleast_1d(ks)])

    def _row(self, label, law, cont) -> tuple[dict[str, Any], Any]:
        from ..analysis import certify, certify_sampled, max_certified_k, sampled_contact_loop, sampled_k_limit
        from ._map_points import is_certified

        c_cert = certify(cont.at(self.k))
        c_range = max_certified_k(cont, self.k_min, k_upper=self.k_max, rel_tol=self.rtol)
        loop = sampled_contact_loop(law, self.model, surface=self.xc, reference=self.xr)
        s_cert = certify_sampled(loop, k=self.k)
        converges = self.converges(law, loop)
        limit = sampled_k_limit(loop, k_min=self.k_min, k_max=self.k_max, rtol=self.rtol,
                                converges=converges, grid=40, trajectories=4, trajectory_steps=200)
        grid = np.geomspace(self.k_min, self.k_max, 40)
        kmax = limit.certified_kmax
        inside = grid[grid <= kmax] if math.isfinite(kmax) else grid[:0]
        row = {
            "loop": label,
            "continuous at k": "certified" if is_certified(c_cert) else c_cert.status,
            "continuous k range": [self.k_min, _finite(c_range.k_max)],
            "continuous Hurwitz limit": _finite(c_range.hurwitz_limit),
            "sampled at k": s_cert.status,
            "sampled k range": [self.k_min, _finite(kmax)],
            "sampled spectral limit": _finite(limit.spectral_limit),
            "simulated boundary": _finite(limit.simulated_limit),
            "sampled reason": s_cert.reason,
            "Ts": loop.sampling_period,
        }
        sim_at_k = bool(converges(np.array([self.k]))[0])
        inside_ok = bool(np.all(converges(inside))) if inside.size else True
        return row, (s_cert, limit, sim_at_k, inside_ok)

    def run(self, progress: Callable[[int], Any] | None = None) -> SampledOutcome:
        from ..analysis import certify_sampled_law

        rows, checks = [], []
        chosen = [lp for i, lp in enumerate(self.loops()) if i in self.include]
        for i, (label, law, cont) in enumerate(chosen):
            row, (s_cert, limit, sim_at_k, inside_ok) = self._row(label, law, cont)
            rows.append(row)
            short = label.split(" ")[0]
            sim = limit.simulated_limit
            kmax = limit.certified_kmax
            no_false = (not s_cert.certified or sim_at_k) and inside_ok
            checks.append(CheckResult(
                id=f"{short}: no sampled certificate where the simulation diverges", scenario=self.name,
                quantity="1 if every certified k (the study's k, the grid points in the certified range) "
                         "converges in simulation",
                value=1.0 if no_false else 0.0, thesis=None, tolerance={"min": 1.0}, passed=bool(no_false),
                source=_SOURCE, status="consistency",
                reason="a certificate is a proof: the implemented loop must converge wherever it is given"))
            below = bool(math.isfinite(kmax) and sim is not None and kmax < sim)
            checks.append(CheckResult(
                id=f"{short}: certified sampled k range below the simulated boundary", scenario=self.name,
                quantity="certified sampled kmax over the simulated stability boundary",
                value=float(kmax / sim) if (sim and math.isfinite(kmax) and math.isfinite(sim)) else
                (0.0 if below else math.nan),
                thesis=None, tolerance={"bound": 1.0}, passed=below, source=_SOURCE, unit="fraction",
                status="consistency",
                reason="the certified range must lie inside the range where the loop converges"))
            checks.append(CheckResult(
                id=f"{short}: sampled loop certified at k = {self.k:g}", scenario=self.name,
                quantity="sampled certificate found and verified (1 = yes)",
                value=1.0 if s_cert.certified else 0.0, thesis=1.0, tolerance={"atol": 0.0},
                passed=bool(s_cert.certified), source=_SOURCE, status="consistency",
                reason="the continuous certificate of this loop is kept by the loop as it runs at Ts = 5 ms"))
            if progress is not None:
                progress(i + 1)
        law = self.loops()[0][1]
        pushed = certify_sampled_law(law, self.model, surface=self.xc, reference=self.xr, lever_arm=0.006,
                                     k=self.k)
        rows.append({"loop": "(5.9) with the force on the arm (lever arm 0.006 m)",
                     "continuous at k": None, "continuous k range": None, "continuous Hurwitz limit": None,
                     "sampled at k": pushed.status, "sampled k range": None, "sampled spectral limit": None,
                     "simulated boundary": None, "sampled reason": pushed.reason, "Ts": law.Ts})
        checks.append(CheckResult(
            id="lever arm > 0: not certified, with the reason", scenario=self.name,
            quantity="1 if the sampled certificate is refused, naming why",
            value=1.0 if (not pushed.certified and "not piecewise affine" in pushed.reason) else 0.0,
            thesis=1.0, tolerance={"atol": 0.0},
            passed=bool(not pushed.certified and "not piecewise affine" in pushed.reason), source=_SOURCE,
            status="consistency", reason="with the force on the arm the contact switches between samples"))
        notes = " ".join(
            f"{r['loop']}: continuous {r['continuous at k']}, range {_range_text(r['continuous k range'])}; "
            f"sampled {r['sampled at k']}, range {_range_text(r['sampled k range'])}, spectral limit "
            f"{_num(r['sampled spectral limit'])}, simulated boundary {_num(r['simulated boundary'])}."
            for r in rows[:-1]) + (" Saturations are left out of the sampled loop (the law's linear part): "
                                   "a certificate holds while nothing saturates.")
        return SampledOutcome(
            name=self.name, title=self.title, source=self.source, runs=(), checks=tuple(checks),
            figures=(FigureSpec(self.name, "sampled-k-ranges", {
                "rows": tuple(rows[:-1]), "k": self.k, "k_max": self.k_max,
                "title": f"Certified k ranges, continuous and sampled (Ts = {law.Ts * 1e3:g} ms), "
                         "beside the simulated boundary"}),),
            notes=notes, rows=tuple(rows))


def _num(x) -> str:
    return "none below k_max" if x is None else f"{x:.4g}"


def _range_text(r) -> str:
    return "none" if r is None or r[1] is None else f"[{r[0]:g}, {r[1]:.4g}]"
