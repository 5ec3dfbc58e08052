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
from scipy.linalg import expm
from scipy.optimize import brentq

__all__ = ["PlantStepper"]


def _at(a: np.ndarray, i: int) -> float:
    return a[i] if a.size > 1 else a[0]


class PlantStepper:
    """Exact propagation of a prepared run (``simulation._simulator.prepare``).

    Parameters
    ----------
    run : _Run
        The validated plant, contact, signals and grid.

    Attributes
    ----------
    events : list of (float, float)
        Located contact switches: (time in s, new mode: 1 contact, 0 free).
    """

    __slots__ = ("run", "events", "_n", "_c_over_k")

    def __init__(self, run) -> None:
        self.run = run
        self.events: list[tuple[float, float]] = []
        self._n = run.x0.size
        self._c_over_k = run.contact.damping / run.contact.k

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

    def advance(self, x: np.ndarray, u: float, kk: int) -> np.ndarray:
        """The state one controller period after sample ``kk`` under the held torque ``u``."""
        run, n = self.run, self._n
        g, c = run.grid, run.contact
        j0 = kk * g.n_sub
        for jj in range(g.n_sub):
            j = j0 + jj
            xc, xcd = _at(run.xc, j), _at(run.xcd, j)
            tau_left = g.h
            while True:
                mode = 1 if self.guard(x, xc, xcd) > 0 else 0
                w = np.array([u, -(c.k * xc + c.damping * xcd) if mode else 0.0, _at(run.fext, j)])
                if tau_left == g.h:  # a whole step: the precomputed matrices
                    xe = run.Phi[mode] @ x + run.Gam[mode] @ w
                else:
                    T = expm(run.Maug[mode] * tau_left)
                    xe = T[:n, :n] @ x + T[:n, n:] @ w
                if c.load_gain == 0 or (1 if self.guard(xe, xc, xcd) > 0 else 0) == mode:
                    x = xe
                    break

                def along(tau, x=x, w=w, mode=mode):
                    T = expm(run.Maug[mode] * tau)
                    return T[:n, :n] @ x + T[:n, n:] @ w

                tau = brentq(lambda s: self.guard(along(s), xc, xcd), 0.0, tau_left,
                             xtol=1e-15, rtol=1e-15)
                self.events.append((j * g.h + (g.h - tau_left) + tau, 1.0 - mode))
                # step just past the root, so the new mode is seen from there on
                x_new = along(tau)
                while (1 if self.guard(x_new, xc, xcd) > 0 else 0) == mode and tau < tau_left:
                    tau = min(tau_left, np.nextafter(tau, np.inf) + 1e-15 * g.h)
                    x_new = along(tau)
                x = x_new
                tau_left -= tau
                if tau_left <= 1e-14 * g.h:
                    break
        return x
