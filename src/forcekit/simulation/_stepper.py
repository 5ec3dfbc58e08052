"""One sample of the plant, exactly: the Python engine's propagation as an object.

:class:`PlantStepper` advances the joint with contact over one controller
period under a held torque, locating every contact switch inside the period by
root finding on the exact solution.  The Python simulator steps it in a loop;
the runtime's simulated joint (:class:`forcekit.runtime.SimulatedJoint`) steps
it once per cycle, so a simulated robot and the offline simulation share one
implementation.

References
----------
C. F. Van Loan, "Computing integrals involving the matrix exponential", IEEE TAC
23(3), 1978 (exact sampling with held inputs); Henriksson 2000, eq. (5.1).
"""

from __future__ import annotations

import numpy as np

from .._core.errors import DivergenceError
from ..models.hybrid import contact_force, contact_guard, holding_torque
from . import _hybrid
from ._hybrid import CHATTER, CHATTER_LIMIT

__all__ = ["PlantStepper", "compiled_advance_sample"]


def compiled_advance_sample():
    """The compiled twin of :func:`._hybrid.advance_sample` (Numba loads on the first call)."""
    from .._core.jit import twin

    return twin(_hybrid.advance_sample)


class PlantStepper:
    """Exact propagation of a prepared run (``simulation._simulator.prepare``).

    Without friction the mode is the contact's (free or pushing); with a
    :class:`~forcekit.models.JointFriction` it is also the motor's: slipping
    with a sign (Coulomb torque as an input offset) or stuck (motor angle and
    velocity held).  The semantics are :func:`._hybrid.advance_sample`, run as
    plain Python: the same source the compiled engine compiles.

    Parameters
    ----------
    run : _Run
        The validated plant, contact, friction, signals and grid.
    compiled : bool
        Step with the compiled twin of the same source (what a backend stepped
        once a cycle wants); the Python engine, the reference, steps the plain one.

    Attributes
    ----------
    events : list of (float, float)
        Located contact switches: (time in s, new mode: 1 contact, 0 free).
    friction_events : list of (float, int)
        Located friction switches: (time in s, new motor mode: 0 stuck, +1 or -1 slipping).
    """

    __slots__ = ("run", "events", "friction_events", "_c_over_k", "_args", "_fstate", "_ev",
                 "_fev", "_scratch", "_advance_sample")

    def __init__(self, run, *, compiled: bool = False) -> None:
        self.run = run
        # the plain source, or its compiled twin (the same source, for a backend stepped once
        # a cycle by a real-time loop: about 5 us a cycle instead of 60)
        self._advance_sample = compiled_advance_sample() if compiled else _hybrid.advance_sample
        self.events: list[tuple[float, float]] = []
        self.friction_events: list[tuple[float, int]] = []
        c, fr, n = run.contact, run.friction, run.x0.size
        self._c_over_k = c.damping / c.k
        if fr is None:
            fpar, hold_row = np.zeros(3), np.zeros(n)
            stick = (run.Phi, run.Gam, run.Maug)
        else:
            fpar, hold_row = np.array([1.0, fr.coulomb, fr.static]), run.hold_row
            stick = (run.Phi_stick, run.Gam_stick, run.Maug_stick)
        self._args = (run.Phi, run.Gam, run.Maug, *stick, fpar, hold_row)
        self._fstate = np.zeros(3)              # decided (at the first step), stuck, sign
        room = 2 * run.grid.n_sub * CHATTER_LIMIT + 1   # the most switches a sample can keep
        self._ev, self._fev = np.empty((room, 2)), np.empty((room, 2))
        self._scratch = tuple(np.empty(k) for k in (3, n, n, n, n))

    def guard(self, x: np.ndarray, xc: float, xcd: float) -> float:
        """Positive exactly when the one-sided spring-damper pushes (:func:`~forcekit.models.hybrid.contact_guard`)."""
        return contact_guard(x[2], x[3], xc, xcd, self._c_over_k)

    def force(self, x: np.ndarray, kk: int) -> float:
        """Force at the end effector (N) at sample ``kk``: contact plus external force."""
        run = self.run
        j0 = kk * run.grid.n_sub
        c = run.contact
        return (contact_force(x[2], x[3], _hybrid.at(run.xc, j0), _hybrid.at(run.xcd, j0), c.k,
                              c.damping) + _hybrid.at(run.fext, j0))

    @property
    def motor_mode(self) -> int | None:
        """0 stuck, +1/-1 slipping, None before the first step or without friction."""
        if self.run.friction is None or self._fstate[0] == 0.0:
            return None
        return int(_hybrid.motor_mode(self._fstate))

    def holding_torque(self, x: np.ndarray, u: float) -> float:
        """The torque friction must supply (Nm) to keep the motor still at ``x`` under ``u``."""
        return holding_torque(self.run.hold_row, x, u)

    def advance(self, x: np.ndarray, u: float, kk: int) -> np.ndarray:
        """The state one controller period after sample ``kk`` under the held torque ``u``."""
        run, g, c = self.run, self.run.grid, self.run.contact
        Phi, Gam, Maug, Phi_s, Gam_s, Maug_s, fpar, hold_row = self._args
        x = np.array(x, dtype=float)
        w, xe, xm, xb, xt = self._scratch
        status, n_ev, n_fev, t = self._advance_sample(
            Phi, Gam, Maug, Phi_s, Gam_s, Maug_s, x, float(u), kk * g.n_sub, g.h, g.n_sub, c.k,
            c.damping, self._c_over_k, c.lever_arm != 0.0, run.xc, run.xcd, run.fext, fpar,
            hold_row, self._fstate, self._ev, 0, self._fev, 0, w, xe, xm, xb, xt)
        self.events.extend((float(a), float(b)) for a, b in self._ev[:min(n_ev, len(self._ev))])
        self.friction_events.extend((float(a), int(b)) for a, b in self._fev[:min(n_fev, len(self._fev))])
        if status == CHATTER:
            raise DivergenceError(
                f"more than {CHATTER_LIMIT} contact or stick-slip switches in one internal "
                f"step at t = {t:.6g} s: chattering", time=t)
        return x
