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
from scipy.optimize import brentq

from .._core.errors import DivergenceError
from .._core.expm import expm_scaled

__all__ = ["PlantStepper"]


def _at(a: np.ndarray, i: int) -> float:
    return a[i] if a.size > 1 else a[0]


_MAX_SWITCHES = 64   # per internal step; more is chattering


class PlantStepper:
    """Exact propagation of a prepared run (``simulation._simulator.prepare``).

    Without friction the mode is the contact's (free or pushing); with a
    :class:`~forcekit.models.JointFriction` it is also the motor's: slipping
    with a sign (Coulomb torque as an input offset) or stuck (motor angle and
    velocity held).  Every switch inside a step is located by root finding on
    the exact solution of the current mode, and the earliest one is taken.

    Parameters
    ----------
    run : _Run
        The validated plant, contact, friction, signals and grid.

    Attributes
    ----------
    events : list of (float, float)
        Located contact switches: (time in s, new mode: 1 contact, 0 free).
    friction_events : list of (float, int)
        Located friction switches: (time in s, new motor mode: 0 stuck, +1 or -1 slipping).
    """

    __slots__ = ("run", "events", "friction_events", "_n", "_c_over_k", "_stuck", "_sign")

    def __init__(self, run) -> None:
        self.run = run
        self.events: list[tuple[float, float]] = []
        self.friction_events: list[tuple[float, int]] = []
        self._n = run.x0.size
        self._c_over_k = run.contact.damping / run.contact.k
        self._stuck: bool | None = None         # decided at the first step (needs the torque)
        self._sign = 0.0

    def guard(self, x: np.ndarray, xc: float, xcd: float) -> float:
        """Positive exactly when the one-sided spring-damper pushes."""
        pen = x[2] - xc
        return min(pen, pen + self._c_over_k * (x[3] - xcd))

    def force(self, x: np.ndarray, kk: int) -> float:
        """Force at the end effector (N) at sample ``kk``: contact plus external force."""
        run = self.run
        j0 = kk * run.grid.n_sub
        xc, xcd = _at(run.xc, j0), _at(run.xcd, j0)
        return float(run.contact.force(x[2], x[3], xc, xcd)) + _at(run.fext, j0)

    @property
    def motor_mode(self) -> int | None:
        """0 stuck, +1/-1 slipping, None before the first step or without friction."""
        if self.run.friction is None or self._stuck is None:
            return None
        return 0 if self._stuck else int(self._sign)

    # --- friction -----------------------------------------------------------------
    def holding_torque(self, x: np.ndarray, u: float) -> float:
        """The torque friction must supply (Nm) to keep the motor still at ``x`` under ``u``."""
        return -(self.run.hold_row @ x) - u

    def _settle(self, x: np.ndarray, u: float) -> None:
        """Motor mode at w1 = 0: stuck if friction can hold it, else slipping the net way."""
        req = self.holding_torque(x, u)
        fr = self.run.friction
        if abs(req) <= fr.static:
            self._stuck = True
        else:
            self._stuck, self._sign = False, -float(np.sign(req))

    def _switch_motor(self, x: np.ndarray, u: float) -> None:
        """The motor's next mode where its guard reaches zero at ``x`` (set w1 = 0 if it stops)."""
        if self._stuck:
            self._stuck, self._sign = False, -float(np.sign(self.holding_torque(x, u)))
        else:
            x[1] = 0.0
            self._settle(x, u)

    def _fric_guard(self, x: np.ndarray, u: float) -> float:
        """Positive while the motor mode holds: s w1 when slipping, Fs - |hold| when stuck."""
        if self._stuck:
            return self.run.friction.static - abs(self.holding_torque(x, u))
        return self._sign * x[1]

    # --- one controller period ----------------------------------------------------
    def advance(self, x: np.ndarray, u: float, kk: int) -> np.ndarray:
        """The state one controller period after sample ``kk`` under the held torque ``u``."""
        run, n = self.run, self._n
        g, c, fr = run.grid, run.contact, run.friction
        if fr is not None and self._stuck is None:
            if x[1] == 0.0:
                self._settle(x, u)
            else:
                self._stuck, self._sign = False, float(np.sign(x[1]))
        j0 = kk * g.n_sub
        for jj in range(g.n_sub):
            j = j0 + jj
            xc, xcd = _at(run.xc, j), _at(run.xcd, j)
            tau_left = g.h
            for _ in range(_MAX_SWITCHES):
                if fr is not None and self._fric_guard(x, u) < 0:
                    # a new held torque breaks the motor away (or the stuck mode no longer
                    # holds) at the very start of the step: switch before propagating
                    x = x.copy()
                    self._switch_motor(x, u)
                    self.friction_events.append((j * g.h + (g.h - tau_left), self.motor_mode))
                mode = 1 if self.guard(x, xc, xcd) > 0 else 0
                stuck = fr is not None and self._stuck
                u_eff = u if fr is None or stuck else u - fr.coulomb * self._sign
                w = np.array([u_eff, -(c.k * xc + c.damping * xcd) if mode else 0.0, _at(run.fext, j)])
                Maug = run.Maug_stick[mode] if stuck else run.Maug[mode]
                if tau_left == g.h:  # a whole step: the precomputed matrices
                    Phi, Gam = ((run.Phi_stick, run.Gam_stick) if stuck else (run.Phi, run.Gam))
                    xe = Phi[mode] @ x + Gam[mode] @ w
                else:
                    T = expm_scaled(Maug, tau_left)
                    xe = T[:n, :n] @ x + T[:n, n:] @ w
                contact = c.lever_arm != 0 and (1 if self.guard(xe, xc, xcd) > 0 else 0) != mode
                motor = fr is not None and self._fric_guard(xe, u) < 0
                if not contact and not motor:
                    x = xe
                    break

                # the compiled exponential (as the compiled engine's): SciPy's goes through
                # threaded BLAS, ~10 calls a located switch cost 6-70 ms on a loaded machine
                def along(tau, x=x, w=w, Maug=Maug, xe=xe, end=tau_left):
                    if tau == end:       # the end point the guards were checked at, bit for bit
                        return xe
                    T = expm_scaled(Maug, tau)
                    return T[:n, :n] @ x + T[:n, n:] @ w

                t_c = t_m = np.inf
                if contact:
                    t_c = brentq(lambda s: self.guard(along(s), xc, xcd), 0.0, tau_left,
                                 xtol=1e-15, rtol=1e-15)
                if motor:
                    t_m = brentq(lambda s: self._fric_guard(along(s), u), 0.0, tau_left,
                                 xtol=1e-15, rtol=1e-15)
                t_now = j * g.h + (g.h - tau_left)
                if t_m <= t_c:
                    tau = t_m
                    x_new = along(tau)
                    self._switch_motor(x_new, u)
                    self.friction_events.append((t_now + tau, self.motor_mode))
                else:
                    tau = t_c
                    self.events.append((t_now + tau, 1.0 - mode))
                    # step just past the root, so the new mode is seen from there on
                    x_new = along(tau)
                    while (1 if self.guard(x_new, xc, xcd) > 0 else 0) == mode and tau < tau_left:
                        tau = min(tau_left, np.nextafter(tau, np.inf) + 1e-15 * g.h)
                        x_new = along(tau)
                x = x_new
                tau_left -= tau
                if tau_left <= 1e-14 * g.h:
                    break
            else:
                raise DivergenceError(
                    f"more than {_MAX_SWITCHES} contact or stick-slip switches in one internal "
                    f"step at t = {j * g.h:.6g} s: chattering", time=j * g.h)
        return x
