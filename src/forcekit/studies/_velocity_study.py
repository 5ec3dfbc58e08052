"""Velocity estimation with a realistic position sensor: observers vs filtered derivative.

Chapter 5 of the thesis takes the motor velocity as the differentiated and
low-pass filtered position, ``s/(0.01 s + 1)``; chapter 6 takes it from the
full-order observer (6.3).  Sec. 6.3 says of the contact experiment of Fig 6.3
that "the velocity signal from the observer is improved a lot as compared to the
differentiated and low-pass filtered signal in Figure 5.5".  This study puts a
number on that claim in simulation: one contact transient like Fig 6.3 under
observer-based impedance control (6.8), measured by a resolver with the ripple
of eqs. (7.1)-(7.2), quantisation and white noise, and three velocity estimates
from the *same* data compared with the true motor velocity x2:

* the forcekit observer: the observer (6.3) implemented as a current estimator
  on the exactly sampled plant, with the measured force as a known input
  through the contact's lever arm (``butterworth_observer(..., lever_arm=g)``);
* the thesis' observer: the same, without the force input (``lever_arm = 0``,
  the model (4.7) has no load input);
* the filtered derivative s/(Tf s + 1) of the measured position, as the
  chapter-5 laws compute it (ramp-invariant discretisation,
  :func:`filtered_derivative`).

Which loop
----------
One loop per run, closed by the law with the forcekit observer (the nominal
run); the thesis' observer and the filtered derivative are run on that run's
data: the commands applied to the plant, the measured positions and forces.
Both observers thus see the same inputs and estimate the same true velocity,
so their errors differ only by the observer.  The loop law's own estimate is
recovered by :func:`~forcekit.simulation.replay` (``states[k]``: the estimate
used for u[k]); the other observer is run by :func:`observer_estimates` on the
applied commands.  Replaying a second law with ``replay`` would not do: that
law computes its own command from its own estimate and its observer predicts
with that command, not the one the plant received, which adds an input error
that is not the observer's (here it would hide about a fifth of the thesis
observer's contact bias).  The sensitivity table also has the run with the loop
closed by the thesis' law.

The scenario ``velocity-estimation`` reports the RMS errors (rad/s), the ratios
rms(derivative)/rms(observer) of both observers, one check (the forcekit
observer's error at most a third of the derivative's), a figure in the style of
Figs 5.5 / 6.3 and a sensitivity table.  The thesis observer's ratio is
reported but not checked: the thesis states no number for it, and in contact
its error is its bias under the unmodelled load, which no sensor property sets.

Sensor (the thesis prints none of these numbers):

* ripple, eq. (7.2): only the dominant k = 2 harmonic, ``a2 = 3 mrad``
  (about 10 arcmin, the accuracy class of an industrial resolver with its
  resolver-to-digital converter: "very small" in position, as sec. 7.1 says,
  but multiplied by the velocity once differentiated); ``b2 = 0.5 rad``, an
  arbitrary phase (it only shifts the ripple along the angle);
* quantisation ``2 pi / 2^16`` rad (9.6e-5 rad): a 16-bit conversion of one
  motor revolution;
* white noise of 1e-4 rad, about one step of that conversion (converter jitter).

This module holds the study (settings, cases, runs) and registers the scenario;
the estimators and their error metrics are in
:mod:`forcekit.studies._velocity_estimators`, the figures in
:mod:`forcekit.report` (``draw_figure`` of the outcome's figure specs).

Notes
-----
* The thesis' observer has no model of the contact load torque on the arm, so
  in contact its estimate settles at a bias (:func:`observer_load_bias`, the
  fixed point of the implemented discrete observer): about 0.5 rad/s of motor
  velocity while the motor stands still.  That bias makes its RMS error over
  the run larger than the filtered derivative's, although in the transient
  (before the contact settles) its error is the smaller.  The forcekit
  observer, told the lever, has no bias; its error is what the ripple,
  quantisation and noise leave after the observer's filtering, plus the
  transient of the motion.  A wrong lever leaves a bias in proportion to the
  lever's error (the "observer lever" rows of the table).
* The filtered derivative's error is the filter's lag (Tf = 10 ms) while the
  motor accelerates and brakes, and in contact the sensor errors passed through
  the filter.  The step-invariant (zero-order-hold) form, which reads a ramp's
  slope 1.27 times too large at Ts = 5 ms, Tf = 10 ms, is in the table for
  comparison.

References
----------
Henriksson 2000, sec. 5.5 and Fig 5.5 (filtered derivative), sec. 6.3 and
Fig 6.3 (observer-based impedance control in contact), eqs. (4.7), (6.1)-(6.3),
(6.8), sec. 7.1 and eqs. (7.1)-(7.2) (resolver nonlinearity); Appendix C
(the filter s/(0.01 s + 1)).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, NamedTuple

from .._core import validate as v
from ..control import (ObserverDesign, ObserverImpedanceController, butterworth_observer,
                       impedance_equilibrium, lqr_design)
from ..models import ContactSpring, PositionSensor, TwoMassJoint, irb2000_joint1
from ..simulation import SimulationResult, replay, simulate
from ..studies import CheckResult, RunOutcome
from ._velocity_estimators import (SensitivityCase, VelocityEstimates, VelocityStudyOutcome,
                                   filtered_derivative, observer_estimates, observer_load_bias)
from ._figure_specs import FigureSpec

__all__ = ["VelocityEstimationStudy", "StudyCase", "NOMINAL_SENSOR"]

#: The realistic sensor of the study (values and reasons in the module docstring).
NOMINAL_SENSOR = PositionSensor(noise_std=1e-4, resolution=2 * math.pi / 2 ** 16,
                                ripple=((2, 3e-3, 0.5),), seed=2000)

_LOOPS = ("forcekit", "thesis")


class StudyCase(NamedTuple):
    """Settings of one row of the study (see :meth:`VelocityEstimationStudy.cases`).

    ``lever_arm`` is the contact's lever arm (m), ``observer_lever_arm`` the one
    the forcekit observer is told, ``loop`` which law closes the loop
    ('forcekit' or 'thesis' observer), ``derivative_method`` 'foh' or 'zoh'.
    """

    label: str
    position_sensor: PositionSensor
    lever_arm: float
    observer_lever_arm: float
    loop: str = "forcekit"
    derivative_method: str = "foh"

    @property
    def run_key(self) -> tuple:
        """What the simulation depends on (rows with equal keys share one run)."""
        return (self.position_sensor, self.lever_arm,
                self.observer_lever_arm if self.loop == "forcekit" else 0.0, self.loop)


@dataclass(frozen=True)
class VelocityEstimationStudy:
    """The velocity-estimation scenario (registered as ``velocity-estimation``).

    Observer-based impedance control (6.8) with LQR weights (K, D, R) and a
    fourth-order Butterworth observer that takes the measured force as an input
    (the forcekit observer) brings the arm from ``x0`` against the screen, as in
    Fig 6.3; the run is measured by ``position_sensor``.  On that run's data the
    estimates are: the law's own (recovered by
    :func:`~forcekit.simulation.replay`), the thesis' observer without the force
    input (:func:`observer_estimates` on the applied commands) and the filtered
    derivative of the measured positions (:func:`filtered_derivative`).

    Parameters
    ----------
    K, D, R : float
        LQR weights of (6.1)-(6.2); Fig 6.3: K = 15, D = 1, R = 1000.
    observer_radius : float
        Radius of the Butterworth observer poles (rad/s); Appendix B.4: 110.
    Ts : float
        Controller period (s).
    contact_stiffness, lever_arm : float
        ContactSpring k (N/rad) and lever arm (m) of the screen.
    observer_lever_arm : float, optional
        Lever arm the forcekit observer is told (m); default the contact's
        ``lever_arm`` (the lever known).
    surface, reference : float
        xc and xr (rad); Fig 6.3: -3 and 0.
    x0 : tuple of 4 float
        Initial state (at rest at -12 rad, the start of Fig 6.3's position plot).
    torque_limit : float
        Saturation of the law (Nm).
    duration : float
        Simulated time (s); Fig 6.3 shows 5 s.
    position_sensor : PositionSensor
        The realistic sensor (:data:`NOMINAL_SENSOR`).
    derivative_time_constant : float
        Tf of the filtered derivative (s).
    required_ratio : float
        The criterion: the forcekit observer's RMS error at least this many times
        smaller than the derivative's.
    transient_until : float
        Split (s) of the informational windowed RMS values.
    sensitivity : bool
        Also run the sensitivity cases.
    model : TwoMassJoint
        The plant and the design model (eq. (4.7)).
    """

    K: float = 15.0
    D: float = 1.0
    R: float = 1000.0
    observer_radius: float = 110.0
    Ts: float = 0.005
    contact_stiffness: float = 5.0
    lever_arm: float = 0.006
    observer_lever_arm: float | None = None
    surface: float = -3.0
    reference: float = 0.0
    x0: tuple[float, float, float, float] = (-12.0, 0.0, -12.0, 0.0)
    torque_limit: float = 0.6
    duration: float = 5.0
    position_sensor: PositionSensor = NOMINAL_SENSOR
    derivative_time_constant: float = 0.01
    required_ratio: float = 3.0
    transient_until: float = 1.0
    sensitivity: bool = True
    model: TwoMassJoint = field(default_factory=irb2000_joint1)
    name: str = "velocity-estimation"
    title: str = "Velocity estimates: observers vs differentiated, low-pass filtered position"
    source: str = ("Henriksson 2000, sec. 6.3 (Fig 6.3 vs Fig 5.5); resolver ripple "
                   "eqs. (7.1)-(7.2), sec. 7.1")

    def __post_init__(self) -> None:
        n = type(self).__name__
        for f in ("K", "D", "R", "observer_radius", "Ts", "contact_stiffness", "duration",
                  "derivative_time_constant", "required_ratio", "transient_until"):
            object.__setattr__(self, f, v.positive(f"{n}.{f}", getattr(self, f)))
        object.__setattr__(self, "lever_arm", v.nonnegative(f"{n}.lever_arm", self.lever_arm))
        if self.observer_lever_arm is not None:
            object.__setattr__(self, "observer_lever_arm",
                               v.nonnegative(f"{n}.observer_lever_arm", self.observer_lever_arm))
        object.__setattr__(self, "torque_limit",
                           v.positive(f"{n}.torque_limit", self.torque_limit, allow_inf=True))
        if not isinstance(self.position_sensor, PositionSensor):
            raise v._fail(f"{n}.position_sensor", self.position_sensor, "a PositionSensor")

    # --- the pieces ---------------------------------------------------------------
    @property
    def force_aware_lever_arm(self) -> float:
        """Lever arm (m) of the forcekit observer: ``observer_lever_arm`` or the contact's."""
        return self.lever_arm if self.observer_lever_arm is None else self.observer_lever_arm

    def observer(self, lever_arm: float | None = None) -> ObserverDesign:
        """Butterworth observer (6.3) with the measured force fed in through ``lever_arm``
        (default :attr:`force_aware_lever_arm`; 0 is the thesis' observer)."""
        lg = self.force_aware_lever_arm if lever_arm is None else lever_arm
        return butterworth_observer(self.model, self.observer_radius, Ts=self.Ts, lever_arm=lg)

    def controller(self, observer_lever_arm: float | None = None) -> ObserverImpedanceController:
        """The law (6.8): LQR (6.1)-(6.2) and the Butterworth observer (6.3).

        The observer takes the measured force through ``observer_lever_arm``
        (default :attr:`force_aware_lever_arm`); ``controller(0.0)`` is the
        thesis' law.
        """
        feedback = lqr_design(self.model, self.K, self.D, self.R)
        return ObserverImpedanceController(feedback, self.observer(observer_lever_arm),
                                           torque_limit=self.torque_limit)

    def cases(self) -> tuple[StudyCase, ...]:
        """The nominal case and each sensitivity case (a :class:`StudyCase` each)."""
        s, lg, og = self.position_sensor, self.lever_arm, self.force_aware_lever_arm
        (k2, a2, b2), *others = s.ripple or ((2, 0.0, 0.0),)
        with_a2 = lambda a: dataclasses.replace(s, ripple=((k2, a, b2), *others))  # noqa: E731
        cases = [StudyCase("nominal", s, lg, og)]
        if not self.sensitivity:
            return tuple(cases)
        cases += [StudyCase(label, sensor, lg, og) for label, sensor in (
            ("ripple a2 = 0", with_a2(0.0)),
            (f"ripple 2x (a2 = {2 * a2 * 1e3:g} mrad)", with_a2(2 * a2)),
            ("no quantisation", dataclasses.replace(s, resolution=0.0)),
            ("12-bit quantisation", dataclasses.replace(s, resolution=2 * math.pi / 2 ** 12)),
            ("no noise", dataclasses.replace(s, noise_std=0.0)),
            (f"noise 10x ({10 * s.noise_std:g} rad)", dataclasses.replace(s, noise_std=10 * s.noise_std)),
            ("ideal sensor", PositionSensor()),
        )]
        # the contact's lever, known to the forcekit observer or not
        scale = og / lg if lg > 0 else 1.0
        cases += [
            StudyCase("measuring-only contact (lever arm 0: the plant does not feel it)", s, 0.0, 0.0),
            StudyCase(f"lever arm 2x ({2 * lg:g} m)", s, 2 * lg, 2 * lg * scale),
            StudyCase(f"observer lever 10% low ({0.9 * og:g} m)", s, lg, 0.9 * og),
            StudyCase(f"observer lever 50% low ({0.5 * og:g} m)", s, lg, 0.5 * og),
            StudyCase("loop closed by the thesis' observer law", s, lg, og, loop="thesis"),
            StudyCase("derivative step-invariant (zoh), nominal run", s, lg, og,
                      derivative_method="zoh"),
        ]
        return tuple(cases)

    @property
    def run_count(self) -> int:
        """Number of simulations :meth:`run` makes (for progress bars)."""
        return len({c.run_key for c in self.cases()})

    def simulate(self, controller=None, position_sensor: PositionSensor | None = None,
                 lever_arm: float | None = None) -> SimulationResult:
        """One run of the contact transient (default: the forcekit observer's law)."""
        controller = controller or self.controller()
        sensor = position_sensor if position_sensor is not None else self.position_sensor
        lg = self.lever_arm if lever_arm is None else lever_arm
        return simulate(self.model, controller, duration=self.duration, reference=self.reference,
                        contact=ContactSpring(k=self.contact_stiffness, lever_arm=lg),
                        surface=self.surface, x0=self.x0, position_sensor=sensor,
                        meta={"scenario": self.name, "lever_arm": lg})

    def estimates(self, result: SimulationResult, loop: str = "forcekit",
                  derivative_method: str = "foh",
                  observer_lever_arm: float | None = None) -> VelocityEstimates:
        """The three velocity estimates at each sample of ``result``.

        Sample k compares the true x2(t_k) with the estimates available at t_k:
        each observer's estimate after it took in y(t_k) (for the loop's law, the
        one it used for u(t_k)), and the filtered derivative of the positions
        measured up to t_k.

        Parameters
        ----------
        result : SimulationResult
            A run of this study.
        loop : {'forcekit', 'thesis'}
            Which law closed the loop of ``result``: its estimate comes from
            :func:`~forcekit.simulation.replay`, the other observer's from
            :func:`observer_estimates` on the applied commands.
        derivative_method : {'foh', 'zoh'}
            See :func:`filtered_derivative`.
        observer_lever_arm : float, optional
            Lever of the forcekit observer (default :attr:`force_aware_lever_arm`).
        """
        if loop not in _LOOPS:
            raise v._fail("loop", loop, "'forcekit' or 'thesis'")
        og = self.force_aware_lever_arm if observer_lever_arm is None else observer_lever_arm
        levers = {"forcekit": og, "thesis": 0.0}
        law = self.controller(levers[loop])
        states, _ = replay(law, result)
        w = {loop: law.state_view(states).velocity_estimate}
        other = "thesis" if loop == "forcekit" else "forcekit"
        w[other] = observer_estimates(self.observer(levers[other]), result)[:, 1]
        n = states.shape[0]
        return VelocityEstimates(
            t=result.t[:n].copy(), true=result.x[:n, 1].copy(), observer=w["forcekit"],
            thesis_observer=w["thesis"],
            derivative=filtered_derivative(result.position_measured[:n], result.Ts,
                                           self.derivative_time_constant,
                                           initial=float(result.x[0, 0]),
                                           method=derivative_method),
            derivative_method=derivative_method)

    # --- the scenario -------------------------------------------------------------
    def run(self, progress: Callable[[int], Any] | None = None) -> VelocityStudyOutcome:
        """Simulate the nominal run and the sensitivity runs; evaluate the check."""
        x_inf, F_inf = impedance_equilibrium(self.K, self.contact_stiffness, self.reference,
                                             self.surface)
        sims: dict[tuple, tuple[str, Any, SimulationResult, dict[str, Any]]] = {}
        rows, nominal = [], None
        for case in self.cases():
            key = case.run_key
            if key not in sims:
                ctrl = self.controller(key[2])
                result = self.simulate(ctrl, case.position_sensor, case.lever_arm)
                params = {"type": "observer-impedance", "K": self.K, "D": self.D, "R": self.R,
                          "c": ctrl.c, "observer_radius": self.observer_radius, "Ts": self.Ts,
                          "torque_limit": self.torque_limit, "lever_arm": case.lever_arm,
                          "loop_observer_lever_arm": key[2], "loop": case.loop,
                          "position_sensor": dataclasses.asdict(case.position_sensor),
                          "derivative_time_constant": self.derivative_time_constant,
                          "velocity_rms_error": {}}
                sims[key] = (case.label, ctrl, result, params)
                if progress is not None:
                    progress(1)
            _, _, result, params = sims[key]
            est = self.estimates(result, case.loop, case.derivative_method,
                                 case.observer_lever_arm)
            if nominal is None:
                nominal = (est, result)
            rows.append(SensitivityCase(
                case.label, est.rms_observer, est.rms_thesis_observer, est.rms_derivative,
                est.ratio, est.thesis_ratio, case.position_sensor, case.lever_arm,
                case.observer_lever_arm, case.loop, case.derivative_method))
            params["velocity_rms_error"][case.label] = {
                "observer_lever_arm": case.observer_lever_arm,
                "derivative_method": case.derivative_method,
                "observer": est.rms_observer, "thesis_observer": est.rms_thesis_observer,
                "derivative": est.rms_derivative, "ratio": est.ratio,
                "thesis_ratio": est.thesis_ratio}
        runs = tuple(RunOutcome(label, params, result, {"x_inf": x_inf, "F_inf": F_inf}, ctrl)
                     for label, ctrl, result, params in sims.values())
        est, result = nominal
        value = est.rms_observer / est.rms_derivative
        bound = 1.0 / self.required_ratio
        check = CheckResult(
            id=f"observer velocity error <= 1/{self.required_ratio:g} of the derivative's",
            scenario=self.name,
            quantity="rms(w_observer - w) / rms(w_derivative - w), forcekit observer (force input)",
            value=value, thesis=None, tolerance={"bound": bound}, passed=bool(value <= bound),
            source=("criterion of this study; the thesis' claim is qualitative (sec. 6.3: "
                    "'improved a lot', Fig 6.3 vs Fig 5.5)"),
            run="nominal", status="assumption",
            assumption=("the observer is told the contact load through the measured force "
                        "(lever_arm), which the thesis' observer lacks; the resolver ripple, "
                        "quantisation and noise are this study's; 'improved a lot' read as a third "
                        "of the derivative's RMS error"))
        thesis_value = est.rms_thesis_observer / est.rms_derivative
        thesis_check = CheckResult(
            id=f"the thesis' observer velocity error <= 1/{self.required_ratio:g} of the derivative's",
            scenario=self.name,
            quantity="rms(w_observer - w) / rms(w_derivative - w), thesis' observer (no force input)",
            value=thesis_value, thesis=None, tolerance={"bound": bound},
            passed=bool(thesis_value <= bound),
            source="sec. 6.3: 'the velocity signal from the observer is improved a lot' (Fig 6.3 "
                   "vs Fig 5.5)", run="nominal", status="not-reproduced",
            reason=("the thesis' observer has no model of the contact load on the arm, so in "
                    "contact its estimate settles at a bias (about 0.5 rad/s of motor velocity "
                    "while the motor stands still) and over the run its RMS error exceeds the "
                    "filtered derivative's; before the contact settles it is the better estimate"))
        bias = observer_load_bias(self.model, self.observer(0.0), float(result.force[-1]),
                                  self.lever_arm)
        rows_t = tuple(rows)
        return VelocityStudyOutcome(
            name=self.name, title=self.title, source=self.source, runs=runs,
            checks=(check, thesis_check),
            figures=(FigureSpec(self.name, "velocity-estimates", {
                         "est": est, "result": result, "required_ratio": self.required_ratio}),
                     FigureSpec(f"{self.name}-sensitivity", "velocity-sensitivity", {
                         "cases": rows_t, "required_ratio": self.required_ratio})),
            estimates=est, sensitivity=rows_t, transient_until=self.transient_until,
            load_bias=bias)
