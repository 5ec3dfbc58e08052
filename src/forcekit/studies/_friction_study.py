"""Friction in the report: sec. 7.2, Fig 7.3, and the releases of Figs 6.4 and 6.7.

Registered as the scenario ``friction-7.2``.  The motor gets Coulomb friction
with stiction, :class:`~forcekit.models.JointFriction` (Fc = 0.1 Nm, Fs =
0.3 Nm, the two levels sec. 7.2 reads off Fig 7.3), its stick-slip switches
located inside the steps.

* **Fig 7.3**: a slow open-loop torque ramp, 0 -> 0.4 Nm in 5 s and back.  The
  joint must start when the torque exceeds 0.3 Nm and get stuck again "at a
  lower level (0.1 Nm)" -- hysteresis.  Since Fs and Fc come from this figure,
  the check is that the simulated joint behaves as the figure shows, not an
  independent measurement.
* **Figs 6.4 and 6.7**: the 50 N push of each scenario and its release, with
  and without friction.  Without it the arm returns (as the frictionless
  scenarios show); with it the arm "does not fully return to the original
  position" (6.4, impedance K = 40) and, under compliance control K = 5, stays
  further away still ("the robot does not move when the force is released",
  6.7): the residual deflection, as a fraction of the deflection before the
  release, must exceed 10 % and be larger for compliance control.

References
----------
Henriksson 2000, sec. 6.3, sec. 7.2, Figs 6.4, 6.7 and 7.3; Karnopp 1985.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any

import numpy as np

from ..models import JointFriction
from ..simulation import simulate
from ..studies import CheckResult, ScenarioOutcome, load_scenario
from ._figure_specs import FigureSpec

__all__ = ["FrictionStudy", "FIG_7_3_FRICTION", "torque_ramp"]

NAME = "friction-7.2"
FIG_7_3_FRICTION = JointFriction(coulomb=0.1, static=0.3)
RELEASE = 11.0                  # s: the 50 N is released (fig6.4.toml, fig6.7.toml)


def torque_ramp(t: float, peak: float = 0.4, rise: float = 5.0) -> float:
    """The open-loop torque of the Fig 7.3 experiment (Nm): up to ``peak`` in ``rise`` s and back."""
    return peak * min(t / rise, max(0.0, (2 * rise - t) / rise))


_TS = 0.005   # the thesis' 5 ms period


class TorqueProgram:
    """An open-loop torque ``f(t)`` (Nm) as a controller, held over each period of ``Ts`` s."""

    def __init__(self, torque: Callable[[float], float] = torque_ramp, Ts: float = _TS) -> None:
        self.torque, self.Ts = torque, Ts

    def initial_state(self, q, r):
        return np.zeros(1)

    def step(self, state, m):
        t = state[0] * self.Ts
        state[0] += 1
        return float(self.torque(t))


_LEVELS = ("the stick-slip friction of Fig 7.3 (static 0.3 Nm, Coulomb 0.1 Nm) on the motor; the "
           "thesis' model (4.7) has none")


def _check(id_, run, quantity, value, thesis, tolerance, passed, source, unit="", **status) -> CheckResult:
    return CheckResult(id_, NAME, quantity, float(value), thesis, tolerance, bool(passed), source, run,
                       unit=unit, **status)


class FrictionStudy:
    """Stick-slip friction on the motor: Fig 7.3 and the releases of Figs 6.4 and 6.7."""

    name = NAME
    title = "Friction (sec. 7.2): stiction and hysteresis, and why the arm does not return"
    source = "Henriksson 2000, sec. 7.2, Fig 7.3, Figs 6.4 and 6.7"

    def run(self, progress: Callable[[int], Any] | None = None) -> ScenarioOutcome:
        checks, notes = [], []
        sc = load_scenario("fig5.4")
        ramp = simulate(sc.model, TorqueProgram(), duration=10.0, engine="python",   # a Python law
                        friction=FIG_7_3_FRICTION)
        moving = ramp.x[:, 1] != 0
        k0 = int(np.argmax(moving))
        k1 = len(moving) - 1 - int(np.argmax(moving[::-1]))
        start, stop = ramp.u[k0 - 1], ramp.u[k1]
        step = 0.4 / 5.0 * _TS
        checks.append(_check("breakaway torque (Fig 7.3)", "ramp", "torque at which the joint starts (Nm)",
                             start, 0.3, {"atol": step}, abs(start - 0.3) <= step,
                             "Fig 7.3: 'does not start to move until the input torque exceeds "
                             "0.3 Nm' (Fs is read off this figure)", "Nm", status="consistency",
                             reason="the static level 0.3 Nm is set from this figure: the check "
                                    "verifies that the simulated joint breaks away at it"))
        checks.append(_check("sticking torque (Fig 7.3)", "ramp", "torque at which the joint sticks (Nm)",
                             stop, 0.1, {"atol": 0.02}, abs(stop - 0.1) <= 0.02,
                             "Fig 7.3: 'gets stuck at a lower level (0.1 Nm)', read off a figure",
                             "Nm", status="assumption",
                             assumption="Coulomb level 0.1 Nm read off Fig 7.3, static 0.3 Nm"))
        notes.append(f"Fig 7.3 ramp: starts at {start:.4f} Nm (t = {ramp.t[k0]:.3f} s), sticks at "
                     f"{stop:.4f} Nm (t = {ramp.t[k1]:.3f} s): below Fc = 0.1 Nm, because the motor "
                     "coasts while u - Fc < 0 brakes it.")
        if progress is not None:
            progress(1)
        releases = {}
        for name, law in (("fig6.4", "impedance K = 40"), ("fig6.7", "compliance K = 5")):
            fractions = {}
            for fr in (None, FIG_7_3_FRICTION):
                res = self._release(name, fr)
                before = res.x[np.searchsorted(res.t, RELEASE - 0.01), 2]
                fractions[fr is not None] = (abs(res.x[-1, 2]) / abs(before), res, before)
            free, with_f = fractions[False][0], fractions[True][0]
            releases[name] = (law, fractions)
            checks.append(_check(f"returns without friction ({name})", law,
                                 "|final arm position| / |deflection before release|", free, None,
                                 {"bound": 1e-3}, free <= 1e-3,
                                 "the frictionless model returns (see the scenario's own checks)",
                                 "fraction", status="consistency",
                                 reason="the model without friction, for comparison"))
            checks.append(_check(f"does not return with friction ({name})", law,
                                 "0.1 - |final| / |deflection before release|", 0.1 - with_f, None,
                                 {"bound": 0.0}, with_f > 0.1,
                                 f"Henriksson 2000, sec. 6.3 ({'Fig 6.4' if name == 'fig6.4' else 'Fig 6.7'})"
                                 ": friction keeps the arm from returning", "fraction",
                                 status="assumption", assumption=_LEVELS))
            notes.append(f"{law} ({name}): deflection {fractions[True][2]:.3f} rad before the release, "
                         f"{fractions[True][1].x[-1, 2]:.3f} rad left 9 s after it with friction "
                         f"({100 * with_f:.0f} %); without friction {fractions[False][2]:.3f} rad, "
                         f"returning to {fractions[False][1].x[-1, 2]:.2e} rad.")
            if progress is not None:
                progress(1)
        imp, comp = (releases[n][1][True][0] for n in ("fig6.4", "fig6.7"))
        checks.append(_check("compliance control sticks more than impedance control", "figs 6.4/6.7",
                             "residual fraction, impedance minus compliance", imp - comp, None,
                             {"bound": 0.0}, comp > imp,
                             "Fig 6.7 'does not move when the force is released' against Fig 6.4 "
                             "'does not fully return'", "fraction", status="assumption",
                             assumption=_LEVELS))
        return ScenarioOutcome(NAME, self.title, self.source, (), tuple(checks),
                               (FigureSpec(NAME, "friction", {"ramp": ramp, "releases": releases,
                                                               "release": RELEASE}),),
                               notes=" ".join(notes))

    @staticmethod
    def _release(name: str, friction):
        sc = load_scenario(name)
        spec = sc.runs[0]
        return simulate(dataclasses.replace(spec.world, friction=friction), spec.controller,
                        duration=spec.duration, reference=spec.reference)

