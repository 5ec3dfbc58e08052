"""Safe gains (registered as ``safe-gains``): the (K, D) certified robustly against a range of walls.

Two safe-gain maps (:mod:`forcekit.studies._safe_gains`), each at every (K, D)
of a small grid: PI impedance control (5.9) with the example's Kc = 0.02,
Ti = 2, for walls k in [1, 10] N/rad (around the thesis' screen, 5 N/rad), and
observer-based impedance control (6.8) with R = 1000 and the Butterworth
observer of radius 110 rad/s (Appendix B.4) for walls k in [1, 500] N/rad (a
soft screen to a stiff one).  Checks: for each law, no robustly certified point
whose simulated runs diverge (a certificate that a run refutes is a false
certificate, or the 5 ms sampling undoing it: declared for PI control, whose
largest dampings the sampled law cannot follow); and the worked example of
sec. 5.4 (K = 5, D = 1), which the thesis certifies at k = 5, certified for the
whole range.  (The PI example over k in [1, 500] is not certified by the
piecewise-quadratic search, nor is k = 500 alone, so that range is not used.)
The certificates run with no refinement of the cells (``refine = 0``): a point
not certified costs one solve, which keeps the study to a few seconds a map.

References
----------
Henriksson 2000, sec. 5.4 (eq. (5.9), worked example), sec. 6.3 (eq. (6.8)),
Appendix B.4; M. Johansson, *Piecewise linear control systems*, PhD thesis,
Lund 1999, Thm 4.1.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

from ..models import TwoMassJoint, irb2000_joint1
from ._scenario import CheckResult
from ._stability import StabilityOutcome

__all__ = ["SafeGainStudy"]

#: why the PI map's certified points need not all converge when run (declared, not hidden)
_PI_SAMPLING = ("the certificates are of the continuous loop (5.9); the implemented law runs sampled "
                "at 5 ms, and at the largest gains (D = 100 for every K, whose derivative gain "
                "700 Kc D = 1400 1/s is far beyond 2/Ts; K = 500 with the least damping) it diverges "
                "against every wall although the continuous loop is certified: continuous certificates "
                "do not cover the sampling (certificates of the sampled loop are a separate analysis)")
_SOURCE_59 = "Henriksson 2000, sec. 5.4: the worked example Kc = 0.02, Ti = 2, K = 5, D = 1 of (5.9)"


@dataclass(frozen=True)
class SafeGainStudy:
    """Safe-gain maps of PI impedance control (5.9) and observer-based impedance control (6.8).

    Parameters
    ----------
    k_range : (float, float)
        The walls (N/rad).
    stiffness, damping : sequence of float
        The grid of PI impedance control (must hold the design point).
    observer_stiffness, observer_damping : sequence of float
        The grid of the LQR weights K, D of the observer law.
    design_point : (float, float)
        (K, D) of the worked example of sec. 5.4.
    executor : str
        Where the points run (see :func:`~forcekit.studies.run_map`).
    workers : int
    model : TwoMassJoint
        Eq. (4.7).
    """

    k_range: tuple[float, float] = (1.0, 10.0)
    observer_k_range: tuple[float, float] = (1.0, 500.0)
    stiffness: Sequence[float] = (0.5, 2.0, 5.0, 50.0, 500.0)
    damping: Sequence[float] = (0.05, 0.2, 1.0, 10.0, 100.0)
    observer_stiffness: Sequence[float] = (1.0, 5.0, 40.0, 100.0, 400.0)
    observer_damping: Sequence[float] = (0.1, 1.0, 5.0, 20.0, 100.0)
    design_point: tuple[float, float] = (5.0, 1.0)
    refine: int = 0
    executor: str = "process"
    workers: int = 2
    duration: float = 20.0
    model: TwoMassJoint = field(default_factory=irb2000_joint1)
    name: str = "safe-gains"
    title: str = "Safe gains: (K, D) certified robustly for a range of walls (PI (5.9), observer (6.8))"
    source: str = "Henriksson 2000, sec. 5.4 (eq. (5.9)), sec. 6.3 (eq. (6.8)), Appendix B.4"
    run_count: int = 2

    def specs(self):
        """The two maps' specifications: PI impedance control (5.9), the observer law (6.8)."""
        from ._safe_gains import safe_gain_spec

        pi = safe_gain_spec("pi", self.k_range, self.stiffness, self.damping, model=self.model,
                            Kc=0.02, Ti=2.0, duration=self.duration, refine=self.refine)
        observer = safe_gain_spec("observer", self.observer_k_range, self.observer_stiffness,
                                  self.observer_damping, model=self.model, R=1000.0, observer=110.0,
                                  duration=self.duration, refine=self.refine)
        return pi, observer

    def run(self, progress: Callable[[int], Any] | None = None) -> StabilityOutcome:
        from ._maps import run_map
        from ._safe_gains import safe_gain_counts, safe_gain_figure

        maps = []
        for spec in self.specs():
            maps.append(run_map(spec, executor=self.executor, workers=self.workers))
            if progress is not None:
                progress(1)
        pi_map, observer_map = maps
        box = _box(pi_map)
        checks = [self._no_false_certificate(pi_map, "PI impedance control (5.9)", declared=_PI_SAMPLING),
                  self._no_false_certificate(observer_map, "observer-based impedance control (6.8)")]
        checks.append(self._design_point_check(pi_map, box))
        figures = (safe_gain_figure(pi_map, stem="safe-gains-pi", design_point=self.design_point),
                   safe_gain_figure(observer_map, stem="safe-gains-observer"))
        rows = []
        notes = []
        for m in maps:
            law = m.spec.fixed["controller"]
            counts = safe_gain_counts(m)
            certified = sum(1 for r in m.records if r.get("certified") is True)
            solve = [r["certificate_seconds"] for r in m.records if r.get("certificate_seconds") is not None]
            rows += [{"controller": law, **r["point"], "certified": r.get("certified"), "status": r.get("status"),
                      "simulated": r.get("simulated"), "certificate_seconds": r.get("certificate_seconds")}
                     for r in m.records]
            notes.append(f"{law}: {certified} of {m.spec.size} points certified robustly for {_box(m)} "
                         f"({', '.join(f'{k}: {v}' for k, v in counts.items())}); certificates "
                         f"{sum(solve):.3g} s in all, map {m.seconds:.3g} s")
        return StabilityOutcome(name=self.name, title=self.title, source=self.source, runs=(),
                                checks=tuple(checks), figures=figures, notes="; ".join(notes) + ".",
                                rows=tuple(rows), details=tuple(maps))

    def _no_false_certificate(self, smap, law: str, declared: str = "") -> CheckResult:
        bad = [r["point"] for r in smap.records if r.get("certified") is True and r.get("simulated") == "diverged"]
        shown = ", ".join(f"K = {p['K']:g}, D = {p['D']:g}" for p in bad[:3])
        return CheckResult(
            id=f"no certified point diverges ({smap.spec.fixed['controller']})", scenario=self.name,
            quantity=f"{law}: robustly certified points whose runs at the walls' corners and middle diverge"
                     + (f" ({shown})" if bad else ""),
            value=float(len(bad)), thesis=None, tolerance={"bound": 0.0}, passed=not bad,
            source="a robust certificate (one Lyapunov function for every wall of the box) against the "
                   "implemented, sampled law simulated at those walls",
            unit="points", status="not-reproduced" if declared else "consistency",
            reason=declared or "the certificates against the simulation; the thesis maps no gains")

    def _design_point_check(self, smap, box: str) -> CheckResult:
        K, D = self.design_point
        rec = next((r for r in smap.records if r["point"] == {"K": float(K), "D": float(D)}), None)
        ok = rec is not None and rec.get("certified") is True
        status = "not on the grid" if rec is None else rec.get("status")
        return CheckResult(
            id="the (5.9) design point is certified for every wall", scenario=self.name,
            quantity=f"K = {K:g}, D = {D:g} certified robustly for {box} (1 = yes; status {status!r})",
            value=1.0 if ok else 0.0, thesis=1.0, tolerance={"atol": 0.0}, passed=ok,
            source=_SOURCE_59 + ", certified there at k = 5; here over the range of walls",
            status="consistency",
            reason="the thesis certifies one wall (k = 5); the range is this reproduction's")


def _box(smap) -> str:
    f = smap.spec.fixed
    return f"k in [{f['kmin']:g}, {f['kmax']:g}] N/rad"
