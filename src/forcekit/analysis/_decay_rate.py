"""The largest decay rate a Lyapunov certificate proves, by bisection on the LMIs.

:func:`max_decay_rate` certifies at alpha = 0 (refining the partition if the
options allow), then brackets and bisects the rate of ``dV/dt <= -alpha V`` on
that partition; :class:`DecayRate` holds the bracket and the certificate.

References
----------
S. Boyd, L. El Ghaoui, E. Feron and V. Balakrishnan, *Linear Matrix
Inequalities in System and Control Theory*, SIAM 1994, sec. 5.1.1.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .._core.errors import ParameterError
from ._lyapunov import Certificate, certify
from ._pwa import PiecewiseAffineSystem

__all__ = ["DecayRate", "max_decay_rate"]


@dataclass(frozen=True, eq=False)
class DecayRate:
    """Outcome of :func:`max_decay_rate`.

    Attributes
    ----------
    alpha : float
        Largest decay rate (1/s) certified: ``dV/dt <= -alpha V`` holds for
        ``certificate``'s V; 0 if only plain decrease was certified, nan if not
        even that.
    alpha_failed : float
        Smallest rate tried that was not certified (inf if none failed).  The
        search brackets the LMIs' limit between ``alpha`` and this; it is not a
        bound on the system's true decay rate (failure is inconclusive).
    certificate : Certificate
        The verified certificate at ``alpha`` (or the failed one at 0).
    solves : int
        Number of certificate searches made.
    """

    alpha: float
    alpha_failed: float
    certificate: Certificate
    solves: int

    @property
    def certified(self) -> bool:
        """True if a certificate (at least for alpha = 0) was found."""
        return self.certificate.certified

    def to_dict(self) -> dict:
        """JSON-friendly mapping."""
        return {"alpha": self.alpha, "alpha_failed": self.alpha_failed, "solves": self.solves,
                "certificate": self.certificate.to_dict()}


def max_decay_rate(system: PiecewiseAffineSystem, method: str = "piecewise", *,
                   rtol: float = 1e-2, max_solves: int = 40, **options) -> DecayRate:
    """The largest decay rate alpha for which :func:`certify` finds a certificate.

    Certifies at alpha = 0 first (with the refinements ``options`` allow), then
    brackets and bisects alpha on that partition (no further refinement) until
    the bracket is narrower than ``rtol`` times alpha.

    Parameters
    ----------
    system, method
        As :func:`certify`.
    rtol : float
        Relative width of the final bracket, in (0, 1).
    max_solves : int
        Upper limit on certificate searches.
    **options
        Passed to :func:`certify` (``solver``, ``refine``, ``scaling``, ...).

    Returns
    -------
    DecayRate

    References
    ----------
    S. Boyd, L. El Ghaoui, E. Feron and V. Balakrishnan, *Linear Matrix
    Inequalities in System and Control Theory*, SIAM 1994, sec. 5.1.1 (decay
    rate as a generalized eigenvalue problem, solved here by bisection).
    """
    if "decay_rate" in options:
        raise ParameterError("decay_rate is what max_decay_rate searches for: do not pass it")
    if not (isinstance(rtol, (int, float)) and 0 < rtol < 1):
        raise ParameterError(f"rtol = {rtol!r}: expected a number in (0, 1)")
    if isinstance(max_solves, bool) or not isinstance(max_solves, int) or max_solves < 2:
        raise ParameterError(f"max_solves = {max_solves!r}: expected an integer >= 2")
    base = certify(system, method, **options)
    solves = 1
    if not base.certified:
        return DecayRate(math.nan, 0.0, base, solves)
    opts = dict(options, refine=0)
    part = base.system
    best, lo, hi = base, 0.0, math.inf
    # initial step: twice the slowest decay of the cells at the origin, at least 1e-3
    rates = [-np.max(np.linalg.eigvals(c.A).real) for c in part.cells if c.contains_origin]
    step = max(1e-3, 2.0 * min(rates)) if rates and min(rates) > 0 else 1.0
    while solves < max_solves:
        alpha = step if math.isinf(hi) else 0.5 * (lo + hi)
        if not math.isinf(hi) and hi - lo <= rtol * max(lo, 1e-12):
            break
        c = certify(part, method, decay_rate=alpha, **opts)
        solves += 1
        if c.certified:
            best, lo = c, alpha
            if math.isinf(hi):
                step *= 2.0
        else:
            hi = alpha
    return DecayRate(lo, hi, best, solves)
