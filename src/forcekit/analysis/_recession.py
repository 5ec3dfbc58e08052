"""The normalised contact loop at infinity: why one stiffness can fail the PWQ LMIs.

Far from the rest point the offsets of the normalised loop
(:meth:`~._contact_loop.ContactLoop.normalized`) are negligible against the
state, and the loop looks like the conewise linear system

    xi' = M xi          where xi_p < 0 (free),
    xi' = A_c(k, c) xi  where xi_p > 0 (contact),

its *recession system*.  For the two-cell partition ``xi_p = -1`` the LMIs of
Johansson (1999, Thm 4.1) restricted to the directions ``x_bar = [x; 0]`` are
exactly the LMIs of the recession system on the two cones: the free cell's
S-procedure and positivity terms are products with the last coordinate and
vanish there, the continuity parametrisation's homogeneous part is
``P_free = P_contact + e_p l^T + l e_p^T`` on both, and principal submatrices
of the unit-margin LMIs keep their margin.  The LMIs are homogeneous, so a
feasible point of the loop's LMIs gives one of the recession system's: when
the recession system's LMIs are infeasible, so are the loop's, however the
solver is tuned (and the same holds for any refinement by hyperplanes through
the rest point, whose recession is the cones cut by the same hyperplanes).

References
----------
M. Johansson, *Piecewise linear control systems*, PhD thesis, Lund 1999,
Theorem 4.1; M. K. Camlibel, W. P. M. H. Heemels and J. M. Schumacher, "On
the stability of bimodal piecewise linear systems", IEEE TAC 48(7), 2003
(conewise linear systems and their recession).
"""

from __future__ import annotations

import math

import numpy as np

from .._core.errors import ParameterError
from ._contact_loop import ContactLoop
from ._pwa import PiecewiseAffineSystem

__all__ = ["recession_system", "recession_feasible", "recession_limit"]


def recession_system(loop: ContactLoop, k: float, c: float = 0.0, *, planes=()) -> PiecewiseAffineSystem:
    """The conewise linear loop ``M`` / ``A_c(k, c)`` split by ``xi_p = 0`` (no offsets).

    ``planes``: hyperplanes ``[h, h0]`` of the normalised loop (as
    :func:`~._robust.certify_robust`); their directions ``h . xi = 0`` cut the
    cones alike (the part at infinity of that refinement).
    """
    if not isinstance(loop, ContactLoop):
        raise ParameterError(f"loop = {loop!r}: expected a ContactLoop")
    from ._robust import _check_planes

    extra = _check_planes(loop, planes)
    H = np.zeros((1, loop.n + 1))
    H[0, loop.position] = 1.0
    z = np.zeros(loop.n)
    system = PiecewiseAffineSystem.from_hyperplanes(
        H, {(-1,): (loop.M, z), (1,): (loop.contact_matrix(k, c), z)},
        state_names=tuple(f"{s}~" for s in loop.state_names),
        description=f"{loop.description}; at infinity, contact k = {k:g}, c = {c:g}",
        labels={(-1,): "no contact", (1,): "contact"})
    for h in extra:
        system = system.split(np.append(h[:loop.n], 0.0))
    return system


def recession_feasible(loop: ContactLoop, k: float, c: float = 0.0, *, method: str = "piecewise",
                       solver: str = "CLARABEL", planes=()) -> str:
    """'certified', 'not certified' or 'numerical trouble': the recession system's LMIs (no refinement)."""
    from ._lyapunov import certify

    return certify(recession_system(loop, k, c, planes=planes), method, solver=solver, refine=0).status


def recession_limit(loop: ContactLoop, k_low: float, k_high: float, c: float = 0.0, *,
                    method: str = "piecewise", solver: str = "CLARABEL",
                    rel_tol: float = 1e-3) -> tuple[float, float] | None:
    """(k_ok, k_fail): the recession LMIs certified at k_ok and reported infeasible at k_fail.

    Bisection between ``k_low`` (certified) and ``k_high`` (infeasible) to
    ``rel_tol``; None if the ends do not bracket such a change.
    """
    if not 0 < k_low < k_high or not math.isfinite(k_high):
        raise ParameterError(f"(k_low, k_high) = ({k_low!r}, {k_high!r}): expected 0 < k_low < k_high")
    kw = dict(method=method, solver=solver)
    if (recession_feasible(loop, k_low, c, **kw) != "certified"
            or recession_feasible(loop, k_high, c, **kw) != "not certified"):
        return None
    lo, hi = float(k_low), float(k_high)
    while hi - lo > rel_tol * lo:
        mid = 0.5 * (lo + hi)
        status = recession_feasible(loop, mid, c, **kw)
        if status == "certified":
            lo = mid
        elif status == "not certified":
            hi = mid
        else:
            break
    return lo, hi
