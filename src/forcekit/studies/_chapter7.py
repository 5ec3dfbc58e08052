"""Chapter 7, identified and compensated: resolver ripple (Figs 7.1-7.2) and friction (Fig 7.3).

Two studies, registered as ``resolver-fig7.1-7.2`` and ``friction-fig7.3``, and
the simulated experiments they (and the tests) run.

* **Resolver** (sec. 7.1): the joint is measured by the velocity study's
  resolver (k = 2 ripple of 3 mrad at phase 0.5 rad, 16-bit quantisation,
  1e-4 rad noise).  A 2 s constant-velocity run (the joint coasting at a
  constant torque from its steady state, so the true angle is exactly linear
  in time) is fitted by :class:`~forcekit.identification.ResolverRippleEstimator`;
  a 10 s run whose speed sweeps up to about 60 rad/s (a falling torque ramp, the
  range of Figs 7.1-7.2) is differentiated as measured and after the
  compensation of (7.2) with the *estimated* a2, b2.  Checks: a2 and b2 within
  2 % of the simulated ones, and the ripple in the differentiated velocity
  (:func:`~forcekit.identification.velocity_ripple`) cut at least 5x.  The
  thesis prints no a2, b2 (it cites its ref. [14]), so these are consistency
  checks of the method on a known sensor.
* **Friction** (sec. 7.2): the joint with the stick-slip friction of
  :class:`~forcekit.models.JointFriction` (Fs = 0.3, Fc = 0.1 Nm, the levels
  read off Fig 7.3, and an extra viscous 0.005 Nm s/rad so the viscous term is
  not just the model's), measured by a 16-bit resolver with noise.  The Fig 7.3
  ramp (0 -> 0.4 Nm in 5 s and back) is *identified*
  (:class:`~forcekit.identification.TorqueRampFriction`): break-away and stick
  levels from the measured position, against the simulated Fs, Fc and against
  the thesis' 0.3 / 0.1 Nm; six velocity-servo runs (+-5, 10, 20 rad/s) give
  the Coulomb and viscous levels per direction
  (:class:`~forcekit.identification.ConstantVelocityFriction`); and the
  identified Coulomb level, fed forward (:class:`~forcekit.control.FrictionCompensation`),
  reduces the offset the compliance-control push of Fig 6.7 leaves after its
  release.

References
----------
Henriksson 2000, sec. 7.1-7.2, eqs. (7.1)-(7.2), Figs 7.1-7.3, Fig 6.7.
"""

from __future__ import annotations

import dataclasses
import math
import warnings
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from ..control import Compensated, FrictionCompensation
from ..identification import (ConstantVelocityFriction, IODataset, ResolverRippleEstimator,
                              TorqueRampFriction, differentiated_velocity, velocity_ripple)
from ..models import JointFriction, PositionSensor, irb2000_joint1
from ..simulation import simulate
from ._figure_specs import FigureSpec
from ._friction_study import TorqueProgram, torque_ramp
from ._scenario import CheckResult, ScenarioOutcome

__all__ = ["ResolverStudy", "FrictionIdentificationStudy", "TorqueProgram", "VelocityServo",
           "steady_state", "constant_torque_run", "torque_ramp_run", "constant_velocity_runs",
           "RESOLVER_SENSOR", "FRICTION", "FRICTION_SENSOR", "SERVO_SPEEDS", "TS"]

TS = 0.005
#: The velocity study's resolver (values and reasons in :mod:`forcekit.studies._velocity_study`).
RESOLVER_SENSOR = PositionSensor(noise_std=1e-4, resolution=2 * math.pi / 2 ** 16,
                                 ripple=((2, 3e-3, 0.5),), seed=2000)
#: Fig 7.3's levels, with a viscous term of its own.
FRICTION = JointFriction(coulomb=0.1, static=0.3, viscous=0.005)
#: No ripple (that is the other study): 16-bit quantisation and noise.
FRICTION_SENSOR = PositionSensor(noise_std=1e-4, resolution=2 * math.pi / 2 ** 16, seed=7)
#: The velocity-servo set points (motor rad/s).
SERVO_SPEEDS = (5.0, 10.0, 20.0, -5.0, -10.0, -20.0)


def _joint():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")     # (4.7)'s known inconsistency, reported by ch4
        return irb2000_joint1()


class VelocityServo:
    """A PI velocity servo on the filtered derivative of the measured position.

    ``u = Kp (e + (1/Ti) int e)``, ``e = w_ref - s/(Tf s + 1) q_m``: the kind of
    loop that holds a joint at a constant speed for a friction experiment.
    """

    def __init__(self, speed: float, Kp: float = 0.05, Ti: float = 0.2, Tf: float = 0.02,
                 Ts: float = TS) -> None:
        self.speed, self.Kp, self.Ti, self.Tf, self.Ts = speed, Kp, Ti, Tf, Ts

    def initial_state(self, q, r):
        return np.array([q, 0.0])           # derivative filter, integral

    def step(self, state, m):
        a = math.exp(-self.Ts / self.Tf)
        state[0] = a * state[0] + (1.0 - a) * m[1]
        e = self.speed - (m[1] - state[0]) / self.Tf
        state[1] += e * self.Ts / self.Ti
        return self.Kp * (e + state[1])


def steady_state(model, torque: float) -> list[float]:
    """``[phi1, w1, phi2, w2]`` of the joint (no friction) coasting at a constant torque (Nm).

    Motor and arm at the same speed, the spring preloaded by what the arm's
    damping takes: the start of a run at exactly constant velocity.
    """
    A, B = np.asarray(model.A), np.asarray(model.B).ravel()
    M = np.array([[A[1, 0], A[1, 1] + A[1, 3]], [A[3, 0], A[3, 1] + A[3, 3]]])
    delta, w = np.linalg.solve(M, -B[[1, 3]] * torque)
    return [float(delta), float(w), 0.0, float(w)]


def _dataset(res) -> IODataset:
    # the last sample has no command (u = NaN): the record ends one sample earlier
    return IODataset.from_arrays(res.u[:-1], res.position_measured[:-1], res.Ts)


def constant_torque_run(torque: float = 0.5, duration: float = 2.0,
                        sensor: PositionSensor = RESOLVER_SENSOR, model=None):
    """The constant-velocity run of the resolver estimate (a SimulationResult)."""
    model = _joint() if model is None else model
    return simulate(model, TorqueProgram(lambda t: torque), duration=duration, engine="python",
                    position_sensor=sensor, x0=steady_state(model, torque))


def torque_ramp_run(friction: JointFriction = FRICTION, sensor: PositionSensor = FRICTION_SENSOR,
                    peak: float = 0.4, rise: float = 5.0, model=None):
    """The Fig 7.3 experiment: torque 0 -> ``peak`` in ``rise`` s and back, from rest."""
    model = _joint() if model is None else model
    return simulate(model, TorqueProgram(lambda t: torque_ramp(t, peak, rise)), duration=2 * rise,
                    engine="python", friction=friction, position_sensor=sensor)


def constant_velocity_runs(friction: JointFriction = FRICTION, sensor: PositionSensor = FRICTION_SENSOR,
                           speeds: Sequence[float] = SERVO_SPEEDS, duration: float = 3.0, model=None):
    """One velocity-servo run per speed (SimulationResults)."""
    model = _joint() if model is None else model
    return [simulate(model, VelocityServo(w), duration=duration, engine="python", friction=friction,
                     position_sensor=dataclasses.replace(sensor, seed=sensor.seed + i))
            for i, w in enumerate(speeds)]


def model_viscous(model) -> float:
    """The joint's own viscous torque per motor speed at constant velocity (Nm s/rad)."""
    return 1.0 / steady_state(model, 1.0)[1]


def _check(scenario, id_, run, quantity, value, thesis, tolerance, passed, source, unit="", **status):
    return CheckResult(id_, scenario, quantity, float(value), thesis, tolerance, bool(passed), source, run,
                       unit=unit, **status)


# --- resolver ----------------------------------------------------------------------------

RESOLVER = "resolver-fig7.1-7.2"
SWEEP = 10.0                # s: Figs 7.1-7.2's time axis


def _sweep_torque(t: float) -> float:
    # a falling ramp: the speed runs from 0 to about -60 rad/s, as in Figs 7.1-7.2
    return -1.4 * min(1.0, t / 8.0)


class ResolverStudy:
    """Resolver ripple: a2, b2 estimated from a constant-velocity run, compensated (Figs 7.1-7.2)."""

    name = RESOLVER
    title = "Resolver ripple (7.1): a2, b2 estimated, the differentiated position compensated (7.2)"
    source = "Henriksson 2000, sec. 7.1, eqs. (7.1)-(7.2), Figs 7.1-7.2"

    def run(self, progress: Callable[[int], Any] | None = None) -> ScenarioOutcome:
        sensor = RESOLVER_SENSOR
        (k, a2, b2), = sensor.ripple
        ident = constant_torque_run(sensor=sensor)
        est = ResolverRippleEstimator(harmonics=(k,)).fit(_dataset(ident))
        ea, eb = est.ripple_.harmonic(k)
        comp = est.ripple_.compensation()
        sweep = simulate(_joint(), TorqueProgram(_sweep_torque), duration=SWEEP, engine="python",
                         position_sensor=sensor)
        qm = sweep.position_measured
        qc = comp.correct(qm)
        before, after = velocity_ripple(qm, TS, degree=5), velocity_ripple(qc, TS, degree=5)
        truth = differentiated_velocity(sweep.motor_position, TS)
        rms = lambda q: float(np.sqrt(np.mean((differentiated_velocity(q, TS) - truth) ** 2)))  # noqa: E731
        if progress is not None:
            progress(1)
        src = "Henriksson 2000, sec. 7.1: 'The constants a2 and b2 were estimated' (no values printed)"
        why = ("the thesis prints no a2, b2: the estimate is checked against the simulated "
               "resolver's (a2 = 3 mrad, b2 = 0.5 rad)")
        checks = [
            _check(RESOLVER, "a2 estimated", "constant velocity", "|estimated a2 / simulated a2 - 1|",
                   abs(ea / a2 - 1), None, {"bound": 0.02}, abs(ea / a2 - 1) <= 0.02, src, "fraction",
                   status="consistency", reason=why),
            _check(RESOLVER, "b2 estimated", "constant velocity", "|estimated b2 / simulated b2 - 1|",
                   abs(eb / b2 - 1), None, {"bound": 0.02}, abs(eb / b2 - 1) <= 0.02, src, "fraction",
                   status="consistency", reason=why),
            _check(RESOLVER, "ripple cut by compensation (Fig 7.1 vs 7.2)", "speed sweep",
                   "velocity ripple before / after compensation", before / after, None,
                   {"min": 5.0}, before >= 5.0 * after,
                   "Henriksson 2000, Fig 7.2: 'The noise is reduced considerably' (no number given)",
                   "ratio", status="consistency",
                   reason="the thesis gives no factor: 5x is this project's requirement"),
        ]
        notes = (f"Constant-velocity run at {est.ripple_.velocity:.1f} rad/s: a2 = {ea * 1e3:.4f} mrad "
                 f"(simulated {a2 * 1e3:g}, std {est.ripple_.amplitude_std[0] * 1e3:.2g}), b2 = {eb:.4f} rad "
                 f"(simulated {b2:g}). Sweep to {np.min(sweep.motor_velocity):.0f} rad/s: the part of the "
                 f"differentiated position periodic in the angle is {before:.3f} rad/s RMS as measured, "
                 f"{after:.4f} rad/s compensated ({before / after:.0f}x); the whole error against the "
                 f"true differentiated position, noise included, {rms(qm):.3f} -> {rms(qc):.3f} rad/s.")
        fig = FigureSpec(RESOLVER, "resolver", {"t": sweep.t[1:], "measured": differentiated_velocity(qm, TS),
                                                "compensated": differentiated_velocity(qc, TS),
                                                "true": truth})
        return ScenarioOutcome(RESOLVER, self.title, self.source, (), tuple(checks), (fig,), notes=notes)


# --- friction ----------------------------------------------------------------------------

FRICTION_ID = "friction-fig7.3"
RELEASE = 11.0                  # s: the 50 N is released (fig6.7.toml)


class FrictionIdentificationStudy:
    """Fig 7.3 identified: break-away and stick levels, Coulomb and viscous terms, compensation."""

    name = FRICTION_ID
    title = "Friction (sec. 7.2) identified: break-away and stick levels, Coulomb and viscous terms"
    source = "Henriksson 2000, sec. 7.2, Fig 7.3, Fig 6.7"

    def run(self, progress: Callable[[int], Any] | None = None) -> ScenarioOutcome:
        from ._registry import load_scenario

        fr, model = FRICTION, _joint()
        ramp = torque_ramp_run(fr, model=model)
        levels = TorqueRampFriction().fit(_dataset(ramp)).levels_
        runs = constant_velocity_runs(fr, model=model)
        cv = ConstantVelocityFriction().fit([_dataset(r) for r in runs]).levels_
        viscous = model_viscous(model) + fr.viscous
        if progress is not None:
            progress(1)
        sc = load_scenario("fig6.7")
        spec = sc.runs[0]
        world = dataclasses.replace(spec.world, friction=fr)
        plain = simulate(world, spec.controller, duration=spec.duration, reference=spec.reference)
        comp_law = Compensated(spec.controller, friction=FrictionCompensation(coulomb=cv.coulomb))
        compensated = simulate(world, comp_law, duration=spec.duration, reference=spec.reference,
                               engine="python")
        offsets = (abs(plain.x[-1, 2]), abs(compensated.x[-1, 2]))
        if progress is not None:
            progress(1)
        ramp_src = "Henriksson 2000, Fig 7.3: 'does not start to move until the input torque exceeds 0.3 Nm'"
        stick_src = "Henriksson 2000, Fig 7.3: 'gets stuck at a lower level (0.1 Nm)', read off a figure"
        sim = "identified from the simulated measurements of a joint with known friction"
        rel = lambda x, ref: x / ref - 1         # noqa: E731
        checks = [
            _check(FRICTION_ID, "break-away level identified", "torque ramp",
                   "|identified break-away / simulated Fs - 1|", abs(rel(levels.breakaway, fr.static)), None,
                   {"bound": 0.05}, abs(rel(levels.breakaway, fr.static)) <= 0.05, ramp_src, "fraction",
                   status="consistency", reason=sim),
            _check(FRICTION_ID, "Coulomb level from the ramp identified", "torque ramp",
                   "|identified Fc / simulated Fc - 1|", abs(rel(levels.coulomb, fr.coulomb)), None,
                   {"bound": 0.05}, abs(rel(levels.coulomb, fr.coulomb)) <= 0.05, stick_src, "fraction",
                   status="consistency", reason=sim),
            _check(FRICTION_ID, "stick reading explained", "torque ramp",
                   "|stick torque / (Fc - rate J / Fv) - 1|", abs(rel(levels.stick, levels.stick_predicted)), None,
                   {"bound": 0.05}, abs(rel(levels.stick, levels.stick_predicted)) <= 0.05,
                   "the joint coasts below Fc on its inertia while the torque falls", "fraction",
                   status="consistency", reason="the lag of the stick reading behind Fc, predicted "
                                                "from the identified J and Fv"),
            _check(FRICTION_ID, "break-away torque (Fig 7.3)", "torque ramp", "identified break-away (Nm)",
                   levels.breakaway, 0.3, {"rtol": 0.05}, abs(rel(levels.breakaway, 0.3)) <= 0.05, ramp_src,
                   "Nm", status="assumption", assumption="Fs = 0.3 Nm simulated, read off Fig 7.3"),
            _check(FRICTION_ID, "sticking torque (Fig 7.3)", "torque ramp", "identified stick torque (Nm)",
                   levels.stick, 0.1, {"atol": 0.02}, abs(levels.stick - 0.1) <= 0.02, stick_src, "Nm",
                   status="assumption", assumption="Fc = 0.1 Nm simulated, read off Fig 7.3"),
        ]
        for d, fc_d, fv_d in (("+", cv.coulomb_pos, cv.viscous_pos), ("-", cv.coulomb_neg, cv.viscous_neg)):
            checks.append(_check(FRICTION_ID, f"Coulomb level ({d} direction)", "constant velocity",
                                 "|identified Fc / simulated Fc - 1|", abs(rel(fc_d, fr.coulomb)), None, {"bound": 0.05},
                                 abs(rel(fc_d, fr.coulomb)) <= 0.05, "Henriksson 2000, sec. 7.2", "fraction",
                                 status="consistency", reason=sim))
            checks.append(_check(FRICTION_ID, f"viscous level ({d} direction)", "constant velocity",
                                 "|identified Fv / simulated (model's + friction's) - 1|", abs(rel(fv_d, viscous)), None,
                                 {"bound": 0.05}, abs(rel(fv_d, viscous)) <= 0.05, "Henriksson 2000, sec. 7.2",
                                 "fraction", status="consistency", reason=sim))
        checks.append(_check(FRICTION_ID, "compensation reduces the stick offset (Fig 6.7)",
                             "fig6.7 push, released", "offset with / without Coulomb feedforward",
                             offsets[1] / offsets[0], None, {"bound": 0.5}, offsets[1] <= 0.5 * offsets[0],
                             "Henriksson 2000, sec. 6.3: 'the robot does not move when the force is "
                             "released' (friction)", "fraction", status="consistency",
                             reason="the thesis did not compensate friction: the identified Coulomb level "
                                    "fed forward must at least halve the offset left by friction"))
        notes = (f"Ramp: breaks away at {levels.breakaway:.4f} Nm (t = {levels.start_time:.3f} s), sticks at "
                 f"{levels.stick:.4f} Nm (t = {levels.stop_time:.3f} s; predicted {levels.stick_predicted:.4f}); "
                 f"least squares over the motion: Fc = {levels.coulomb:.4f} Nm, Fv = {levels.viscous:.5f} Nm s/rad, "
                 f"J = {levels.inertia:.5f} kg m^2. Constant velocity: Fc+ = {cv.coulomb_pos:.4f}, "
                 f"Fc- = {cv.coulomb_neg:.4f} Nm, Fv+ = {cv.viscous_pos:.5f}, Fv- = {cv.viscous_neg:.5f} Nm s/rad "
                 f"(simulated Fs {fr.static:g}, Fc {fr.coulomb:g} Nm, Fv {viscous:.5f} = the joint's "
                 f"{model_viscous(model):.5f} + {fr.viscous:g}). Fig 6.7 push with friction: "
                 f"{offsets[0]:.3f} rad left after the release, {offsets[1]:.3f} rad with Coulomb feedforward "
                 f"of the identified {cv.coulomb:.4f} Nm.")
        fig = FigureSpec(FRICTION_ID, "friction-identified", {
            "ramp": ramp, "levels": levels, "simulated": fr, "velocities": np.array(cv.velocities),
            "torques": np.array(cv.torques), "lines": cv, "push": (plain, compensated), "release": RELEASE})
        return ScenarioOutcome(FRICTION_ID, self.title, self.source, (), tuple(checks), (fig,), notes=notes)
