"""A law's run-time parameters: names, units, safe ranges, and the law with new values.

The thesis changed gains while its controllers ran (the outputs L1-L5 of the
Simulink template, sec. 3.2).  Here a law lists what may change at run time::

    law.tunable()                    # {"K": Tunable("K", "N/rad", 5.0, 0, inf, ...), ...}
    law.with_parameters(K=60.0)      # a new, validated law; the old one is unchanged

A value outside a parameter's safe range is refused with the range in the
message.  The ranges are physical validity (a stiffness is positive, an
integral time is at least one period) plus cheap documented bounds; a value in
range is *valid*, not *certified*: certify a design (``forcekit certify``)
before running far from the one certified.

What a change re-computes is said by :attr:`Tunable.redesign`: for the
chapter-5 laws nothing (the gains are the kernel's parameters); for the
observer laws of chapter 6 a change of K or D is a new LQR design
(:func:`~forcekit.control.lqr_design` on the design's own model, with its R,
q3 and q4), and what follows from L (c = (l1 + l3)/K, lr, N) follows.

References
----------
Henriksson 2000, sec. 3.2 (outputs L1-L5: parameters changed at run time),
eqs. (5.2)-(5.4), (6.1)-(6.2), (6.8)-(6.10).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from .._core.errors import ParameterError

__all__ = ["Tunable", "check_parameter_values", "redesign_feedback"]

_INF = math.inf


@dataclass(frozen=True)
class Tunable:
    """One run-time parameter of a law.

    Attributes
    ----------
    name : str
        The parameter's name (the law's field, e.g. ``"K"``).
    unit : str
        Its unit (e.g. ``"N/rad"``).
    value : float
        Its value in the law it was read from.
    low, high : float
        The safe range; ``low_open`` / ``high_open`` say whether an end is
        excluded (``high = inf`` with ``high_open=False`` admits inf, e.g. an
        integral time of inf for P control).
    doc : str
        What it is and why the range is what it is.
    redesign : str
        What a change re-computes ("" for nothing).
    """

    name: str
    unit: str
    value: float
    low: float
    high: float
    doc: str
    low_open: bool = False
    high_open: bool = True
    redesign: str = ""

    @property
    def range_text(self) -> str:
        """The safe range as text, e.g. ``"0 < K < inf N/rad"``."""
        lo = "<" if self.low_open else "<="
        hi = "<" if self.high_open else "<="
        unit = f" {self.unit}" if self.unit else ""
        return f"{self.low:.6g} {lo} {self.name} {hi} {self.high:.6g}{unit}"

    def contains(self, value: float) -> bool:
        """True if ``value`` lies in the safe range."""
        if math.isnan(value):
            return False
        above = value > self.low if self.low_open else value >= self.low
        below = value < self.high if self.high_open else value <= self.high
        return above and below

    def check(self, value: Any, owner: str = "") -> float:
        """``value`` as a float, or a ParameterError naming the safe range."""
        where = f"{owner}.{self.name}" if owner else self.name
        if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
            raise ParameterError(f"{where} = {value!r}: expected a real number in {self.range_text}")
        value = float(value)
        if not self.contains(value):
            raise ParameterError(f"{where} = {value!r}: outside its safe range {self.range_text} "
                                 f"({self.doc})")
        return value

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


def listing(tunables: Mapping[str, Tunable]) -> str:
    """``"K (N/rad), D (N s/rad)"``: the names a law accepts, for error messages."""
    if not tunables:
        return "none (this law has no run-time parameters)"
    return ", ".join(f"{t.name} ({t.unit})" if t.unit else t.name for t in tunables.values())


def check_parameter_values(owner: str, tunables: Mapping[str, Tunable],
                           values: Mapping[str, Any]) -> dict[str, float]:
    """The values as floats, each a known parameter in its safe range (else a ParameterError)."""
    checked = {}
    for name, value in values.items():
        if name not in tunables:
            raise ParameterError(f"{owner} has no run-time parameter {name!r}: expected one of "
                                 f"{listing(tunables)}")
        checked[name] = tunables[name].check(value, owner)
    return checked


@dataclass(frozen=True)
class _Plant:
    # the model a state-feedback design keeps (A, B): all lqr_design reads of it
    A: np.ndarray
    B: np.ndarray


def redesign_feedback(feedback, *, K: float | None = None, D: float | None = None):
    """The LQR design (6.1)-(6.2) of ``feedback`` redone with new weights K and/or D.

    The same model (the design's ``A``, ``B``), the same ``R`` and the other
    entries of ``Qc`` (q3, q4, any off-diagonal terms); K = Qc[0, 0],
    D = Qc[1, 1].  One Riccati solve (milliseconds: not a thing to do inside a
    control cycle).
    """
    from ._lqr import lqr_design

    Q = np.array(feedback.Qc, dtype=float)
    if K is not None:
        Q[0, 0] = K
    if D is not None:
        Q[1, 1] = D
    return lqr_design(_Plant(np.asarray(feedback.A), np.asarray(feedback.B)), K=Q[0, 0], D=Q[1, 1],
                      R=feedback.R, Qc=Q)


def stiffness_tunable(value: float, unit: str, doc: str, redesign: str = "") -> Tunable:
    return Tunable("K", unit, value, 0.0, _INF, doc, low_open=True, redesign=redesign)


def damping_tunable(value: float, unit: str, doc: str, redesign: str = "") -> Tunable:
    return Tunable("D", unit, value, 0.0, _INF, doc, redesign=redesign)


def gain_tunable(name: str, value: float, unit: str, doc: str) -> Tunable:
    return Tunable(name, unit, value, 0.0, _INF, doc, low_open=True)


def integral_time_tunable(name: str, value: float, Ts: float, doc: str) -> Tunable:
    # at least one period: a discrete integrator faster than its sample rate only adds lag
    # and overshoot (its per-sample gain Ts/Ti would exceed 1); inf switches the integral off
    return Tunable(name, "s", value, Ts, _INF, doc + f"; at least one period Ts = {Ts:g} s, "
                   "inf for none", high_open=False)
