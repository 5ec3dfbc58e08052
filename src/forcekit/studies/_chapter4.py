"""Chapter 4 of the thesis, reproduced: identification of joint one (scenario ``ch4``).

The thesis identified joint one of the IRB2000 in four steps (sec. 4.2-4.5):
a velocity step response (Fig 4.2), an open-loop PRBS experiment (Fig 4.3), an
ARMAX [4 2 2 1] model at 10 ms (Appendix B.1, Fig 4.4), and a grey-box
continuous-time fit of (4.5) at 5 ms started from values read off the step
response and the Bode plot through (4.6) (Appendix B.2, model (4.7), Figs
4.5-4.6), validated by simulation (Fig 4.7).  This scenario runs the same
pipeline on simulated experiments, so the answer is known:

* the plant is the physically consistent two-mass joint with the transfer
  function of (4.7) (:meth:`TwoMassJoint.from_transfer_parameters` of the
  preset's K, T, zz, wz, zp, wp).  (4.7) itself is not consistent
  (th6/th2 = -1, th7/th1 = -0.736), so it has no physical parameters to recover;
* experiments as in sec. 4.2: a 0.1 Nm torque step for 4 s with the velocity
  (differenced measured angle) as output, and the thesis' PRBS (25 s at 5 ms,
  +-0.6 Nm, dominating frequency 20 Hz), plus a second PRBS record (another
  seed) for validation; every angle measured with white noise (5e-4 rad, five
  times the velocity study's converter jitter) and 16-bit quantisation;
* the initial values come from the step response (velocity gain, T) and the
  Welch estimate of the frequency response (resonance and antiresonance,
  half-power damping), through (4.6) -- no person reads a plot;
* the grey-box fit is :class:`~forcekit.identification.TwoMassPEM` on the six
  physical parameters (output error, the thesis' K = 0), with the thesis'
  initial-angle parameter par(8) estimated;
* the seven-theta form is examined for identifiability at (4.7).

Checks: the six physical parameters and K, T, zz, wz, zp, wp within 2 % of the
plant's; the validation simulation fit >= 90 %; the seven-theta form rank 6
(not identifiable) with its null direction; the ARMAX model's one-step
prediction fit on the Appendix B.1 validation part >= 90 %.

References
----------
Henriksson 2000, sec. 4.2-4.5, eqs. (4.4)-(4.7), Figs 4.2-4.7, Appendix B.1-B.2.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .._core import validate as v
from ..identification import (FrequencyResponseEstimate, IdentifiabilityResult, IODataset,
                              ResonanceEstimate, StepResponseEstimate, TwoMassPEM,
                              estimate_frequency_response, initial_model, open_loop_response, prbs,
                              resonance_parameters, step, step_response_parameters,
                              two_mass_identifiability)
from ..models import PositionSensor, TwoMassJoint, irb2000_joint1
from ..studies import CheckResult, ScenarioOutcome
from ._figure_specs import FigureSpec

__all__ = ["Chapter4Study", "Chapter4Outcome", "CH4_SENSOR", "RIPPLE_SENSOR"]

#: Angle measurement of the experiments: white noise 5e-4 rad, 16-bit quantisation.
CH4_SENSOR = PositionSensor(noise_std=5e-4, resolution=2 * math.pi / 2 ** 16, seed=41)
#: The same with the resolver ripple of sec. 7.1 (k = 2, 3 mrad): a sensitivity case.
RIPPLE_SENSOR = dataclasses.replace(CH4_SENSOR, ripple=((2, 3e-3, 0.5),))

PHYSICAL = ("J1", "J2", "k", "d", "D1", "D2")
TRANSFER = ("K", "T", "zz", "wz", "zp", "wp")
_SIMULATED = ("the thesis' measured records are not published: the data are simulated from the "
              "(4.7)-consistent joint, so this checks that the method recovers a known plant, not "
              "a thesis number")
_SOURCE_PARAM = ("true value of the simulated plant: the consistent joint with the transfer "
                 "function of (4.7); thesis sec. 4.4 fits (4.5) with pem at 5 ms")


def consistent_plant() -> TwoMassJoint:
    """The physically consistent two-mass joint with the transfer function of (4.7)."""
    return TwoMassJoint.from_transfer_parameters(
        irb2000_joint1().transfer_parameters(),
        name="consistent joint with the transfer function of (4.7)")


def _measured(data: IODataset, sensor: PositionSensor, velocity: bool = False) -> IODataset:
    """Apply the sensor to the true angle; for ``velocity`` difference the measured angle."""
    y = sensor.measure(data.y[:, 0], sensor.noise(data.N))
    names, units = ("phi1",), ("rad",)
    if velocity:
        y = np.concatenate([[0.0], np.diff(y) / data.Ts])
        names, units = ("w1",), ("rad/s",)
    return IODataset(data.u, y, data.Ts, input_names=("tau",), output_names=names,
                     input_units=("Nm",), output_units=units, name=data.name)


@dataclass(frozen=True, eq=False)
class Chapter4Outcome(ScenarioOutcome):
    """A :class:`ScenarioOutcome` with everything the identification produced."""

    plant: TwoMassJoint | None = None
    step_data: IODataset | None = None
    prbs_data: IODataset | None = None
    validation_data: IODataset | None = None
    step_estimate: StepResponseEstimate | None = None
    frequency_response: FrequencyResponseEstimate | None = None
    resonance: ResonanceEstimate | None = None
    initial: TwoMassJoint | None = None
    pem: TwoMassPEM | None = None
    armax: Any = None
    armax_fit: float | None = None
    identifiability: IdentifiabilityResult | None = None
    validation_fit: float = math.nan
    estimation_fit: float = math.nan
    ripple_errors: dict[str, float] = field(default_factory=dict)

    def errors(self) -> dict[str, float]:
        """Relative errors (%) of the six physical and six transfer parameters."""
        tp, te = self.plant.physical(), self.pem.model_.physical()
        out = {n: 100.0 * (getattr(te, n) / getattr(tp, n) - 1.0) for n in PHYSICAL}
        fp, fe = self.plant.transfer_parameters(), self.pem.model_.transfer_parameters()
        out.update({n: 100.0 * (getattr(fe, n) / getattr(fp, n) - 1.0) for n in TRANSFER})
        return out

    def table(self) -> list[dict[str, Any]]:
        """Rows: parameter, true, initial, estimate, std, error (%)."""
        rows = []
        tp, ti = self.plant.physical(), self.initial.physical()
        err = self.errors()
        for n in PHYSICAL:
            rows.append({"parameter": n, "true": getattr(tp, n), "initial": getattr(ti, n),
                         "estimate": self.pem.params_[n], "std": self.pem.std_[n],
                         "error_percent": err[n]})
        fp, fi = self.plant.transfer_parameters(), self.initial.transfer_parameters()
        fe = self.pem.model_.transfer_parameters()
        for n in TRANSFER:
            rows.append({"parameter": n, "true": getattr(fp, n), "initial": getattr(fi, n),
                         "estimate": getattr(fe, n), "std": math.nan, "error_percent": err[n]})
        return rows


@dataclass(frozen=True)
class Chapter4Study:
    """The chapter-4 pipeline on simulated experiments (registered as ``ch4``).

    Parameters
    ----------
    Ts : float
        Sample time of the experiments and of the grey-box fit (s); thesis 5 ms.
    duration, amplitude, dominating_frequency : float
        The PRBS (s, Nm, Hz): thesis 25 s, +-0.6 Nm, 20 Hz.
    step_amplitude, step_duration, step_start : float
        The velocity step experiment (Nm, s, s): about 0.1 Nm for 4 s (Fig 4.2).
    sensor : PositionSensor
        Angle measurement of all experiments (:data:`CH4_SENSOR`).
    ripple_sensor : PositionSensor or None
        A second measurement of the PRBS record with resolver ripple, fitted
        for the sensitivity note (not checked).
    seed : int
        PRBS seed of the estimation record (the validation record uses seed + 1).
    rtol : float
        Allowed relative error of the parameters (0.02).
    min_fit : float
        Required validation and ARMAX prediction fits (%).
    """

    Ts: float = 0.005
    duration: float = 25.0
    amplitude: float = 0.6
    dominating_frequency: float = 20.0
    step_amplitude: float = 0.1
    step_duration: float = 4.0
    step_start: float = 0.5
    sensor: PositionSensor = CH4_SENSOR
    ripple_sensor: PositionSensor | None = RIPPLE_SENSOR
    seed: int = 1
    rtol: float = 0.02
    min_fit: float = 90.0
    name: str = "ch4"
    title: str = "Identification of joint one: step, PRBS, ARMAX and grey-box fit (chapter 4)"
    source: str = "Henriksson 2000, sec. 4.2-4.5, eqs. (4.4)-(4.7), Figs 4.2-4.7, Appendix B"

    def __post_init__(self) -> None:
        n = type(self).__name__
        for f in ("Ts", "duration", "amplitude", "dominating_frequency", "step_amplitude",
                  "step_duration", "rtol", "min_fit"):
            object.__setattr__(self, f, v.positive(f"{n}.{f}", getattr(self, f)))
        object.__setattr__(self, "step_start", v.nonnegative(f"{n}.step_start", self.step_start))

    run_count = 1

    def experiments(self, plant: TwoMassJoint) -> tuple[IODataset, IODataset, IODataset]:
        """(step with velocity output, PRBS estimation record, PRBS validation record)."""
        s = step(self.step_duration, self.Ts, amplitude=self.step_amplitude,
                 start=self.step_start, name="velocity step (Fig 4.2)")
        step_data = _measured(open_loop_response(plant, s), dataclasses.replace(
            self.sensor, seed=self.sensor.seed + 100), velocity=True)
        records = []
        for k, label in ((0, "PRBS experiment (Fig 4.3)"), (1, "PRBS validation record")):
            u = prbs(self.duration, self.Ts, amplitude=self.amplitude,
                     dominating_frequency=self.dominating_frequency, seed=self.seed + k,
                     name=label)
            records.append(_measured(open_loop_response(plant, u),
                                     dataclasses.replace(self.sensor, seed=self.sensor.seed + k)))
        return step_data, records[0], records[1]

    def run(self, progress: Callable[[int], Any] | None = None) -> Chapter4Outcome:
        """Simulate the experiments, identify, validate and evaluate the checks."""
        plant = consistent_plant()
        step_data, data, vdata = self.experiments(plant)
        step_est = step_response_parameters(step_data)
        fr = estimate_frequency_response(data)
        res = resonance_parameters(fr, T=step_est.T)
        initial = initial_model(fr, step_est)
        pem = TwoMassPEM(estimate_x0=True, initial=initial).fit(data)
        vfit = pem.fit_percent(vdata)
        efit = pem.fit_percent(data, initial_state="fitted")
        ident = two_mass_identifiability(irb2000_joint1(), "theta")
        armax, armax_fit = _armax(data)
        ripple = {}
        if self.ripple_sensor is not None:
            raw = IODataset(data.u, _true_angle(plant, data), data.Ts)
            rdata = _measured(raw, self.ripple_sensor)
            rp = TwoMassPEM(estimate_x0=True, initial=initial).fit(rdata)
            tp = plant.physical()
            ripple = {n: 100.0 * (rp.params_[n] / getattr(tp, n) - 1.0) for n in PHYSICAL}
        if progress is not None:
            progress(1)
        outcome = Chapter4Outcome(
            name=self.name, title=self.title, source=self.source, runs=(), checks=(),
            plant=plant, step_data=step_data, prbs_data=data, validation_data=vdata,
            step_estimate=step_est, frequency_response=fr, resonance=res, initial=initial,
            pem=pem, armax=armax, armax_fit=armax_fit, identifiability=ident,
            validation_fit=vfit, estimation_fit=efit, ripple_errors=ripple)
        checks = self._checks(outcome)
        return dataclasses.replace(
            outcome, checks=checks, notes=self._notes(outcome),
            figures=tuple(FigureSpec(stem, kind, {"outcome": outcome}) for stem, kind in (
                (self.name, "ch4-validation"), (f"{self.name}-step", "ch4-step"),
                (f"{self.name}-prbs", "ch4-prbs"), (f"{self.name}-bode", "ch4-bode"),
                (f"{self.name}-pzmap", "ch4-pzmap"))))

    def _checks(self, o: Chapter4Outcome) -> tuple[CheckResult, ...]:
        # The thesis identified the real robot from measurements that are not published:
        # these checks hold the methods to a simulated plant whose truth is known.
        checks = []
        tp, te = o.plant.physical(), o.pem.model_.physical()
        fp, fe = o.plant.transfer_parameters(), o.pem.model_.transfer_parameters()
        for group, true, est, what in (("physical", tp, te, PHYSICAL),
                                       ("transfer", fp, fe, TRANSFER)):
            for n in what:
                t, e = float(getattr(true, n)), float(getattr(est, n))
                checks.append(CheckResult(
                    id=f"grey-box {n} within {100 * self.rtol:g} %", scenario=self.name,
                    quantity=f"estimated {n} ({group} parameter)", value=e, thesis=t,
                    tolerance={"rtol": self.rtol},
                    passed=bool(abs(e - t) <= self.rtol * abs(t)), source=_SOURCE_PARAM,
                    run="grey-box PEM", status="consistency", reason=_SIMULATED))
        checks.append(CheckResult(
            id=f"validation simulation fit >= {self.min_fit:g} %", scenario=self.name,
            quantity="simulation fit of the grey-box model on the validation record",
            value=o.validation_fit, thesis=None, tolerance={"min": self.min_fit},
            passed=bool(o.validation_fit >= self.min_fit),
            source="thesis sec. 4.5, Fig 4.7 (validation by simulation)", run="grey-box PEM",
            unit="%", status="consistency", reason=_SIMULATED))
        ident = o.identifiability
        null = ", ".join(f"{n} {x:+.3f}" for n, x in zip(ident.names, ident.null_space_absolute[0])
                         ) if ident.null_space.size else "none"
        checks.append(CheckResult(
            id="seven-theta form (4.5) not identifiable: rank 6", scenario=self.name,
            quantity="rank of d(transfer-function coefficients)/d(th1..th7) at (4.7)",
            value=float(ident.rank), thesis=6.0, tolerance={"atol": 0.0},
            passed=bool(ident.rank == 6 and not ident.identifiable),
            source=f"(4.4) has six coefficients for seven thetas; null direction (absolute, "
                   f"unit norm): {null}", run="identifiability", status="consistency",
            reason="a structural property of the thesis' form (4.5), found here: the thesis "
                   "estimated all seven thetas freely and states no rank"))
        if o.armax_fit is not None:
            checks.append(CheckResult(
                id=f"ARMAX [4 2 2 1] one-step prediction fit >= {self.min_fit:g} %",
                scenario=self.name,
                quantity="one-step prediction fit on the Appendix B.1 validation part",
                value=o.armax_fit, thesis=None, tolerance={"min": self.min_fit},
                passed=bool(o.armax_fit >= self.min_fit),
                source="thesis Appendix B.1 (armax(zi, [4 2 2 1]), h = 10 ms)", run="ARMAX",
                unit="%", status="consistency",
                reason="simulated PRBS data of the (4.7)-consistent joint stand in for the thesis' "
                       "measured record (its orders, decimation and split); the thesis prints no "
                       "fit, so the 90 % is this reproduction's criterion"))
        return tuple(checks)

    def _notes(self, o: Chapter4Outcome) -> str:
        err = o.errors()
        worst = max(err, key=lambda n: abs(err[n]))
        s = o.step_estimate
        text = [
            "Plant: the consistent joint with the transfer function of (4.7) -- (4.7) itself "
            "violates th6/th2 = th7/th1 and has no physical parameters. Measurement: white "
            f"noise {self.sensor.noise_std:g} rad and 16-bit quantisation on every angle.",
            f"Step response: velocity gain {s.gain:.4g} rad/s/Nm, T = {s.T:.4g} s. "
            f"Frequency response: wz = {o.resonance.wz:.4g}, wp = {o.resonance.wp:.4g} rad/s "
            f"(thesis Fig 4.6: 92 and 141), zz = {o.resonance.zz:.3g}, zp = {o.resonance.zp:.3g}.",
            f"Grey-box PEM (physical, output error, par(8) estimated): largest error "
            f"{worst} {err[worst]:+.3f} %; {o.pem.nfev_} evaluations; fit on the estimation "
            f"record {o.estimation_fit:.3f} %, on the validation record {o.validation_fit:.3f} %.",
            o.identifiability.notes,
        ]
        if o.armax is not None:
            sim = o.armax.fit_percent(_b1_split(o.prbs_data)[1], "simulation")
            text.append(f"ARMAX [4 2 2 1] at 10 ms: one-step prediction fit {o.armax_fit:.2f} %, "
                        f"simulation fit {sim:.1f} % (the integrator lets simulation errors "
                        "drift; the thesis judged the ARMAX model by its Bode plot and could not "
                        "convert it to (4.3)).")
        if o.ripple_errors:
            w = max(o.ripple_errors, key=lambda n: abs(o.ripple_errors[n]))
            text.append("Sensitivity (not checked): with the resolver ripple of sec. 7.1 "
                        f"(k = 2, 3 mrad) on the PRBS record the largest physical error is {w} "
                        f"{o.ripple_errors[w]:+.2f} %: the ripple is a deterministic error and "
                        "does not average out.")
        return " ".join(text)


def _true_angle(plant: TwoMassJoint, data: IODataset) -> np.ndarray:
    from ..identification import simulate_two_mass

    return simulate_two_mass(plant, data.Ts, data.u[:, 0])


def _b1_split(data: IODataset):
    from ..identification import appendix_b1_split

    return appendix_b1_split(data)


def _armax(data: IODataset):
    """ARMAX [4 2 2 1] on the Appendix B.1 preparation; (model, prediction fit) or (None, None)."""
    try:
        from ..identification import ARMAX
    except ImportError:
        return None, None
    zi, zv = _b1_split(data)
    model = ARMAX(4, 2, 2, 1).fit(zi)
    return model, float(model.fit_percent(zv, "prediction"))
