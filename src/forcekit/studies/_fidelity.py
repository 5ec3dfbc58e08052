"""Two readings of the thesis' Simulink diagrams, as labelled hypotheses (not fits).

The thesis prints two gains in its Simulink diagrams that no equation names:
"0.07" in the force path of Fig C.4 and "0.09" on the block ``l_r`` of Fig C.8.
Both equal, to the printed digits, ``l_r = l1 + l3`` of an LQR design of eqs.
(6.1)-(6.2) with D = 1, R = 1000: the K = 5 design of Figs 6.7-6.8 (l_r =
0.0708) and a K = 8 design (0.0895).  ``l1 + l3`` is the reference gain of
(6.10) that makes the stationary gain one (at rest the model (4.7) needs
u = 0 and x1 = x3, so u = -L x + l_r r = 0 gives x = r).

Two studies read the figures with these gains, beside today's runs:

* ``reading-force-gain`` (:class:`ForceGainReading`): Figs 6.4-6.6 show
  deflections of about -20 rad (K = 40) and -22 rad (K = 30) under the 50 N
  push; with the force scaling sec. 6.3 states, c = (l1 + l3)/K = 0.005, the
  model yields -3.1 and -3.8 rad (fig6.4, fig6.6 declare it not reproduced),
  and compliance control (K = 5) deflects *more* than impedance control,
  against sec. 6.3 (fig6.7).  The hypothesis: the thesis' runs had the
  constant c = l_r(K = 5) in the force path of (6.8).
* ``reading-fig6.9`` (:class:`InnerLoopReading`): Fig 6.9's inner position
  loop (6.10) is the design whose l_r is the 0.09 of Fig C.8 (K = 8), instead
  of the K = 40 design of fig6.9.toml.

Nothing is adjusted to the figures' curves: each gain is computed from a
design whose weight is the whole number whose l_r is nearest the printed gain
(:func:`design_for_printed_gain`), and every check states the hypothesis.

References
----------
Henriksson 2000, eqs. (6.1)-(6.3), (6.8)-(6.10); sec. 6.3, 6.4; Figs 6.4-6.9;
Appendix C, Figs C.3, C.4, C.7, C.8.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence
from typing import Any

from .._core.errors import ParameterError
from ..control import StateFeedbackDesign, lqr_design
from ._figure_specs import FigureSpec
from ._metrics import METRICS
from ._registry import load_scenario
from ._scenario import CheckResult, RunOutcome, RunSpec, ScenarioOutcome

__all__ = ["ForceGainReading", "InnerLoopReading", "reference_gain", "design_for_printed_gain",
           "FIG_C4_GAIN", "FIG_C8_GAIN", "PRINTED_DIGITS", "DEFLECTION_READING_TOLERANCE"]

FIG_C4_GAIN = 0.07          # Nm/N: the gain printed in the force path of Fig C.4
FIG_C8_GAIN = 0.09          # Nm/rad: the block "l_r" of Fig C.8
PRINTED_DIGITS = 2          # both are printed with two decimals
# A value read off Figs 6.4-6.6: their position axes run -25..0 (or 5) rad with a tick
# every 5 rad and no number is printed, so a curve's level is known to about half a
# tick spacing.
DEFLECTION_READING_TOLERANCE = 2.5   # rad
WEIGHTS = tuple(float(K) for K in range(1, 41))   # whole K of the thesis' range (5 .. 40)
AT = 10.99                  # s: just before the release (fig6.4.toml)


def reference_gain(design: StateFeedbackDesign) -> float:
    """l_r = l1 + l3 (Nm/rad): the reference gain of (6.10) with unit stationary gain.

    At rest the joint (4.7) needs u = 0 and x1 = x3, so u = -L x + l_r r holds
    x = r exactly when l_r = l1 + l3.
    """
    return float(design.L[0] + design.L[2])


def design_for_printed_gain(model, printed: float, *, D: float = 1.0, R: float = 1000.0,
                            weights: Sequence[float] = WEIGHTS) -> tuple[StateFeedbackDesign, float]:
    """The design of (6.1)-(6.2) among ``weights`` whose l_r is nearest ``printed``.

    Parameters
    ----------
    model : TwoMassJoint
        The plant (4.7).
    printed : float
        A gain as the thesis prints it (Nm/rad).
    D, R : float
        The other weights (the thesis' D = 1, R = 1000).
    weights : sequence of float
        The candidate weights K (default the whole numbers 1..40).

    Returns
    -------
    (StateFeedbackDesign, float)
        The design and its l_r.

    Raises
    ------
    ParameterError
        If ``weights`` is empty.
    """
    if not len(weights):
        raise ParameterError("weights = (): expected at least one weight K to design for")
    designs = [lqr_design(model, K=K, D=D, R=R) for K in weights]
    best = min(designs, key=lambda d: abs(reference_gain(d) - printed))
    return best, reference_gain(best)


def _printed(value: float) -> float:
    return round(value, PRINTED_DIGITS)


def _gain_check(scenario: str, figure: str, design: StateFeedbackDesign, printed: float,
                what: str) -> CheckResult:
    """l_r of ``design`` as the thesis prints it: within half a unit of the last digit."""
    lr = reference_gain(design)
    half_digit = 0.5 * 10.0 ** -PRINTED_DIGITS
    return CheckResult(
        f"l_r = l1 + l3 of the K = {design.K:g} design prints as {figure}'s {printed:g}", scenario,
        "l1 + l3 (Nm/rad)", lr, printed, {"atol": half_digit}, abs(lr - printed) <= half_digit,
        f"{figure}: the gain {printed:g} ({what}); eqs. (6.1)-(6.2) with D = 1, R = 1000", "",
        unit="Nm/rad", status="assumption",
        assumption=f"a reading of {figure}, not a fit: the unnamed gain {printed:g} is l_r = l1 + l3 of "
                   f"the LQR design with K = {design.K:g}, D = 1, R = 1000 (the whole weight K whose "
                   f"l_r = {lr:.4f} is nearest {printed:g}); printed with {PRINTED_DIGITS} decimals, so "
                   f"the tolerance is half a unit of the last digit")


def _run(spec: RunSpec, scenario: str) -> RunOutcome:
    from ..simulation import simulate   # the compiled engine loads with the run, not the registry

    result = simulate(spec.world, spec.controller, duration=spec.duration, reference=spec.reference,
                      meta={"scenario": scenario, "run": spec.label, "params": spec.params,
                            "reference_unit": spec.controller.reference_unit})
    return RunOutcome(spec.label, spec.params, result, spec.predicted(), controller=spec.controller)


def _metric(name: str, spec: RunSpec, run: RunOutcome, *, at: float | None = None,
            other: tuple[RunSpec, RunOutcome] | None = None) -> float:
    pair = None if other is None else (other[0], other[1].result)
    return METRICS[name].evaluate(spec, run.result, at=at, other=pair)


def _spec(scenario: str, label: str) -> RunSpec:
    return next(r for r in load_scenario(scenario).runs if r.label == label)


class ForceGainReading:
    """Figs 6.4-6.6 with the constant force gain c = l_r(K = 5) = 0.0708: a hypothesis.

    Today's runs (fig6.4 K = 40, fig6.6 K = 30, fig6.7 compliance K = 5, with
    c = (l1 + l3)/K as sec. 6.3 states) beside the same runs of impedance
    control (6.8) with c = l_r of the K = 5 design, the gain Fig C.4 prints as
    0.07.  Checks: that l_r; the hypothesis' deflections against Figs 6.4-6.6
    (about -20 rad at K = 40, -22 rad at K = 30, within half a tick of the
    figures' axes); and sec. 6.3's contrast, compliance control deflecting
    less than impedance control.
    """

    name = "reading-force-gain"
    title = ("Hypothesis, not a fit: Figs 6.4-6.6 with the constant force gain 0.07 = l1 + l3 of the "
             "K = 5 design (Fig C.4)")
    source = "Henriksson 2000, Figs 6.4-6.8, Fig C.4, sec. 6.3; eqs. (6.1)-(6.3), (6.8)-(6.9)"
    run_count = 5

    def run(self, progress: Callable[[int], Any] | None = None) -> ScenarioOutcome:
        today = {"K=40": _spec("fig6.4", "K=40"), "K=30": _spec("fig6.6", "K=30"),
                 "compliance K=5": _spec("fig6.7", "K=5")}
        compliance = today["compliance K=5"]
        design, c = design_for_printed_gain(compliance.model, FIG_C4_GAIN)
        specs = {f"today {label}": dataclasses.replace(s, label=f"today {label}")
                 for label, s in today.items()}
        for label in ("K=40", "K=30"):
            s = today[label]
            specs[f"hypothesis {label}"] = dataclasses.replace(
                s, label=f"hypothesis {label}", controller=dataclasses.replace(s.controller, force_scaling=c))
        runs = {}
        for label, s in specs.items():
            runs[label] = _run(s, self.name)
            if progress is not None:
                progress(1)
        hyp = (f"hypothesis, not a fit: impedance control (6.8) with the constant c = l_r(K = 5) = {c:.4f} "
               f"Nm/N (Fig C.4's {FIG_C4_GAIN:g}) in place of sec. 6.3's c = (l1 + l3)/K")
        why_tol = (f"; tolerance {DEFLECTION_READING_TOLERANCE:g} rad, half the 5 rad tick spacing of the "
                   "figures' position axes: the thesis prints no number, the level is read off the curve")
        checks = [_gain_check(self.name, "Fig C.4", design, FIG_C4_GAIN, "in its force path")]
        for label, thesis, fig in (("K=40", -20.0, "Figs 6.4/6.5"), ("K=30", -22.0, "Fig 6.6")):
            key = f"hypothesis {label}"
            value = _metric("deflection_at", specs[key], runs[key], at=AT)
            tol = {"atol": DEFLECTION_READING_TOLERANCE}
            checks.append(CheckResult(
                f"hypothesis {label}: deflection during the push as {fig} (about {thesis:g} rad)", self.name,
                "deflection_at", value, thesis, tol, abs(value - thesis) <= tol["atol"],
                f"{fig}, position panel, read off the figure", key, at=AT, unit="rad",
                status="assumption", assumption=hyp + why_tol))
        key = "hypothesis K=40"
        error = _metric("deflection_error_at", specs[key], runs[key], at=AT)
        checks.append(CheckResult(
            "hypothesis K=40: deflection = static gain of the closed loop", self.name, "deflection_error_at",
            error, None, {"bound": 0.01}, error <= 0.01,
            "eqs. (6.3), (6.8) at rest with 50 N on the arm (observer_loop_equilibrium)", key, at=AT,
            unit="fraction", status="consistency",
            reason="the hypothesis' deflection is the static gain of its closed-loop model, not a transient"))
        other = (specs[key], runs[key])
        ratio = _metric("deflection_ratio_at", specs["today compliance K=5"], runs["today compliance K=5"],
                        at=AT, other=other)
        checks.append(CheckResult(
            "compliance K=5 deflects less than impedance K=40 under the hypothesis "
            "(|deflection| ratio < 1)", self.name, "deflection_ratio_at", ratio, None, {"bound": 0.99},
            ratio <= 0.99,
            "sec. 6.3: 'The position deviation is quite small, although K is chosen considerably smaller "
            "than for the impedance control' (Figs 6.7-6.8 against 6.4-6.5)", "today compliance K=5",
            at=AT, other=key, unit="", status="assumption",
            assumption=hyp + "; compliance control (6.9) has no force term, so its run is today's"))
        deflections = {k: _metric("deflection_at", specs[k], runs[k], at=AT) for k in specs}
        notes = (f"A reading of Fig C.4, not a fit: its gain {FIG_C4_GAIN:g} equals l_r = l1 + l3 = {c:.4f} "
                 f"Nm/rad of the K = {design.K:g}, D = 1, R = 1000 design (the design of Figs 6.7-6.8). "
                 "Deflections 0.01 s before the release: today (c = (l1 + l3)/K = "
                 f"{today['K=40'].controller.c:.4f} and {today['K=30'].controller.c:.4f} Nm/N) "
                 f"K = 40 {deflections['today K=40']:.2f} rad, K = 30 {deflections['today K=30']:.2f} rad, "
                 f"compliance K = 5 {deflections['today compliance K=5']:.2f} rad (more than impedance "
                 "control, against sec. 6.3); with the hypothesis' c = "
                 f"{c:.4f} Nm/N K = 40 {deflections['hypothesis K=40']:.2f} rad, K = 30 "
                 f"{deflections['hypothesis K=30']:.2f} rad (Figs 6.4-6.6: about -20 and -22 rad), and "
                 "compliance control deflects less, as sec. 6.3 says. The reading leaves compliance "
                 "control as it is: its deflection stays beyond Fig 6.7's axis (-4..2 rad), declared not "
                 "reproduced in fig6.7. Sec. 6.3 states c = (l1 + l3)/K "
                 "(0.005 for K = 40), so fig6.4, fig6.6 and fig6.7 keep that law and declare the "
                 "thesis' numbers not reproduced; this study only shows which gain would reproduce them.")
        order = ("today K=40", "today K=30", "today compliance K=5")
        columns = (
            ("today: c = (l1 + l3)/K (sec. 6.3)", tuple(runs[k] for k in order)),
            (f"hypothesis: c = l_r(K = 5) = {c:.4f} Nm/N", (runs["hypothesis K=40"], runs["hypothesis K=30"],
                                                            runs["today compliance K=5"])),
        )
        figure = FigureSpec(self.name, "readings", {
            "columns": columns, "panels": ("control", "position"),
            "title": "A 50 N push, released at 11 s: impedance K = 40, K = 30 and compliance K = 5",
            "marks": {"position": ((-20.0, "Figs 6.4/6.5 (K = 40), read off"),
                                   (-22.0, "Fig 6.6 (K = 30), read off"))}})
        return ScenarioOutcome(self.name, self.title, self.source, tuple(runs.values()), tuple(checks),
                               (figure,), notes=notes)


class InnerLoopReading:
    """Fig 6.9 with the inner loop whose l_r is Fig C.8's 0.09 (K = 8): a hypothesis.

    Today's fig6.9 run (inner loop (6.10) from the K = 40 design, l_r = 0.200)
    beside the same run with the K = 8 design (l_r = 0.0895), the outer PI
    force loop, its limits and the force steps unchanged.  Checks: that l_r,
    and fig6.9's checks of the steps (settled to 1 %, overshoot below 20 %,
    the position limit reached) on the hypothesis' run.  fig6.9's check that
    the torque saturates is not carried over: the softer inner loop stays
    below the limit (the notes give its peak torque).
    """

    name = "reading-fig6.9"
    title = ("Hypothesis, not a fit: Fig 6.9 with the inner loop whose l_r is Fig C.8's 0.09 "
             "(the K = 8 design)")
    source = "Henriksson 2000, Fig 6.9, Fig C.8, sec. 6.4; eqs. (6.1)-(6.3), (6.10)"
    run_count = 2
    CARRIED = ("step_settling_error", "step_overshoot", "position_limit_headroom")

    def run(self, progress: Callable[[int], Any] | None = None) -> ScenarioOutcome:
        scenario = load_scenario("fig6.9")
        today = scenario.runs[0]
        design, lr = design_for_printed_gain(today.model, FIG_C8_GAIN)
        ctrl = dataclasses.replace(today.controller, feedback=design)
        specs = {
            "today K=40": dataclasses.replace(today, label="today K=40"),
            f"hypothesis K={design.K:g}": dataclasses.replace(
                today, label=f"hypothesis K={design.K:g}", controller=ctrl,
                design={**today.design, "K": design.K}),
        }
        runs = {}
        for label, s in specs.items():
            runs[label] = _run(s, self.name)
            if progress is not None:
                progress(1)
        key = f"hypothesis K={design.K:g}"
        hyp = (f"hypothesis, not a fit: the inner loop (6.10) is the K = {design.K:g}, D = 1, R = 1000 design "
               f"with l_r = {lr:.4f} Nm/rad (Fig C.8's {FIG_C8_GAIN:g}); the outer PI loop, its limits and "
               "the force steps are fig6.9's")
        checks = [_gain_check(self.name, "Fig C.8", design, FIG_C8_GAIN, "the block l_r of the inner loop")]
        for c in scenario.checks:
            if c.quantity not in self.CARRIED or c.step is not None:
                continue
            value = METRICS[c.quantity].evaluate(specs[key], runs[key].result, after=c.after, at=c.at)
            status = {"status": c.status, "assumption": f"{c.assumption}; {hyp}" if c.assumption else "",
                      "reason": f"{c.reason}; {hyp}" if c.reason else ""}
            checks.append(CheckResult(f"hypothesis K={design.K:g}: {c.id}", self.name, c.quantity, value,
                                      c.thesis, dict(c.tolerance), c.passes(value), c.source, key,
                                      c.after, c.at, unit=c.unit, **status))
        peaks = {k: float(abs(r.result.u[:-1]).max()) for k, r in runs.items()}
        overshoot = {k: _metric("step_overshoot", specs[k], runs[k]) for k in specs}
        notes = (f"A reading of Fig C.8, not a fit: its block l_r = {FIG_C8_GAIN:g} equals l1 + l3 = {lr:.4f} "
                 f"Nm/rad of the K = {design.K:g}, D = 1, R = 1000 design (the whole weight whose l_r is "
                 f"nearest; K = 9 gives {reference_gain(lqr_design(today.model, K=9.0, D=1.0, R=1000.0)):.4f}, "
                 "also printed 0.09). Worst overshoot of the force steps: today (K = 40, l_r = "
                 f"{today.controller.reference_gain_value:.4f}) {100 * overshoot['today K=40']:.1f} %, "
                 f"hypothesis {100 * overshoot[key]:.1f} %. Peak torque: today {peaks['today K=40']:.3f} Nm "
                 f"(saturated at {today.controller.torque_limit:g} Nm), hypothesis {peaks[key]:.3f} Nm, so "
                 "the conditional integration of the outer loop is not exercised under this reading "
                 "(fig6.9 exercises it). The thesis prints no outer-loop gains: both runs use fig6.9's.")
        figure = FigureSpec(self.name, "readings", {
            "columns": ((f"today: inner loop K = 40, l_r = {today.controller.reference_gain_value:.4f}",
                         (runs["today K=40"],)),
                        (f"hypothesis: K = {design.K:g}, l_r = {lr:.4f} (Fig C.8's 0.09)", (runs[key],))),
            "panels": ("position_reference", "position", "force"),
            "title": "Step changes in force reference in contact (Fig 6.9): two inner loops"})
        return ScenarioOutcome(self.name, self.title, self.source, tuple(runs.values()), tuple(checks),
                               (figure,), notes=notes)
