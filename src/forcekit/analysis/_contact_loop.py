"""A closed loop against a one-sided contact, affine in the contact's stiffness and damping.

Every built-in law closed around the two-mass joint (4.7) and the contact (5.1)
has the same shape::

    z' = M z + m + f F          (continuous; ``z+ = ...`` for a sampled loop)
    F  = k (z_p - xc) + c z_v   while z_p > xc, else 0

with M, m the loop in free space, f the column through which the contact force
enters (the controller's measured force, and the load on the arm when the
contact pushes back), z_p the arm position and z_v the arm velocity.  The
cells' data are affine in (k, c), but the equilibrium moves with k, so a
Lyapunov function centred on one equilibrium cannot serve a range of k.  In the
coordinates

    xi = (z - z*(k, c)) / |d|,    d = xc - z*_p(k, c)

(z* the equilibrium, d its signed distance to the surface) the loop is

    contact:  xi' = (M + f (k e_p + c e_v)^T) xi                 (in contact at rest)
    free:     xi' = M xi - k f                                   (the contact cell's
                                                                  field minus the spring)

split by the fixed hyperplane ``xi_p = -1`` (``xi_p = +1`` when the loop rests
in free space, with the roles of the offsets swapped).  Both cells are affine
in (k, c) and the partition does not depend on them, so LMIs that hold at the
corners of a box of (k, c) hold on the whole box, and a Lyapunov function V of
the normalised loop gives ``V((z - z*(k, c)) / |d(k, c)|)`` for every (k, c)
in it.  The equilibrium side does not change inside a box: d = 0 only where the
free-space rest point lies on the surface, which does not depend on (k, c).

Model of the damped contact: the damper acts while the arm penetrates (it may
pull, as in the piecewise affine models of the literature); the simulator's
surface lets go when the force, not the penetration, reaches zero.  With
``c = 0`` the two agree.

References
----------
Henriksson 2000, eqs. (5.1), (5.7)-(5.9), (6.8).  M. Johansson, *Piecewise
linear control systems*, PhD thesis, Lund 1999 (PWQ Lyapunov functions of
PWA systems).  S. Boyd, L. El Ghaoui, E. Feron and V. Balakrishnan, *Linear
Matrix Inequalities in System and Control Theory*, SIAM 1994, sec. 5.1
(polytopic systems: LMIs affine in the data hold on the convex hull of the
vertices).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from .._core import validate as v
from .._core.errors import ParameterError
from ._pwa import ORIGIN_RTOL, PiecewiseAffineSystem

__all__ = ["ContactLoop", "impedance_contact_loop", "observer_contact_loop"]


@dataclass(frozen=True, eq=False)
class ContactLoop:
    """A loop ``z' = M z + m + f F`` (or ``z+ = ...``) with a one-sided contact force F.

    Parameters
    ----------
    M : array (n, n)
        The loop in free space.
    m : array (n,)
        Its constant input (the reference terms).
    force_input : array (n,)
        f: how the contact force (N) enters the loop's states.
    position, velocity : int
        Indices of the arm position (rad) and arm velocity (rad/s) in z.
    surface : float
        Surface position xc (rad).
    state_names : tuple of str
        One name per state (optional).
    description : str
        What loop this is (law, gains, equation).
    sampling_period : float or None
        None for a continuous loop; Ts (s) for a sampled one, ``z+ = M z + m + f F``.
    """

    M: np.ndarray
    m: np.ndarray
    force_input: np.ndarray
    position: int
    velocity: int
    surface: float
    state_names: tuple[str, ...] = ()
    description: str = ""
    sampling_period: float | None = None

    def __post_init__(self) -> None:
        M = v.matrix("ContactLoop.M", self.M, (None, None))
        n = M.shape[0]
        if M.shape != (n, n):
            raise ParameterError(f"ContactLoop.M has shape {M.shape}: expected a square matrix")
        m = v.matrix("ContactLoop.m", np.reshape(np.asarray(self.m, float), (1, -1)), (1, n)).reshape(n)
        f = v.matrix("ContactLoop.force_input", np.reshape(np.asarray(self.force_input, float), (1, -1)),
                     (1, n)).reshape(n)
        for name in ("position", "velocity"):
            idx = getattr(self, name)
            if isinstance(idx, bool) or not isinstance(idx, (int, np.integer)) or not 0 <= idx < n:
                raise ParameterError(f"ContactLoop.{name} = {idx!r}: expected a state index in 0..{n - 1}")
            object.__setattr__(self, name, int(idx))
        object.__setattr__(self, "surface", v.real("ContactLoop.surface", self.surface))
        names = tuple(self.state_names)
        if names and len(names) != n:
            raise ParameterError(f"ContactLoop.state_names = {names!r}: expected {n} names (or none)")
        if self.sampling_period is not None:
            object.__setattr__(self, "sampling_period",
                               v.positive("ContactLoop.sampling_period", self.sampling_period))
        object.__setattr__(self, "M", v.frozen(M))
        object.__setattr__(self, "m", v.frozen(m))
        object.__setattr__(self, "force_input", v.frozen(f))
        object.__setattr__(self, "state_names", names)

    # --- the cells ------------------------------------------------------------
    @property
    def n(self) -> int:
        return self.M.shape[0]

    @property
    def discrete(self) -> bool:
        return self.sampling_period is not None

    def _unit(self, i: int) -> np.ndarray:
        e = np.zeros(self.n)
        e[i] = 1.0
        return e

    def contact_matrix(self, k: float, c: float = 0.0) -> np.ndarray:
        """``M + f (k e_p + c e_v)^T``: the loop while the arm penetrates."""
        return self.M + np.outer(self.force_input, k * self._unit(self.position) + c * self._unit(self.velocity))

    def _rest(self, M: np.ndarray, m: np.ndarray) -> np.ndarray:
        lhs = (np.eye(self.n) - M) if self.discrete else M
        rhs = m if self.discrete else -m
        try:
            return np.linalg.solve(lhs, rhs)
        except np.linalg.LinAlgError:
            raise ParameterError(f"{self.description or 'the loop'}: no unique stationary point "
                                 "(the loop matrix is singular)") from None

    def free_equilibrium(self) -> np.ndarray:
        """The rest point in free space (independent of the contact)."""
        return self._rest(self.M, self.m)

    def rests_in_contact(self) -> bool:
        """True when the free-space rest point lies beyond the surface, so the loop rests in contact."""
        return bool(self.free_equilibrium()[self.position] > self.surface)

    def equilibrium(self, k: float, c: float = 0.0) -> np.ndarray:
        """The stationary point z* against a contact of stiffness k (N/rad) and damping c (N s/rad)."""
        k, c = v.positive("k", k), v.nonnegative("c", c)
        if not self.rests_in_contact():
            return self.free_equilibrium()
        return self._rest(self.contact_matrix(k, c), self.m - self.force_input * k * self.surface)

    def distance(self, k: float, c: float = 0.0) -> float:
        """d = xc - z*_p: the rest point's signed distance to the surface (rad; < 0 in contact)."""
        return float(self.surface - self.equilibrium(k, c)[self.position])

    # --- the PWA systems ------------------------------------------------------
    def at(self, k: float, c: float = 0.0) -> PiecewiseAffineSystem:
        """The loop against (k, c) in states relative to its equilibrium (not normalised)."""
        return self._system(k, c, scale=1.0)

    def normalized(self, k: float, c: float = 0.0) -> PiecewiseAffineSystem:
        """The loop against (k, c) in ``xi = (z - z*) / |d|``: the partition ``xi_p = -+1`` is fixed.

        Raises
        ------
        ParameterError
            If the rest point lies on the surface (d = 0): no normalisation exists.
        """
        d = self.distance(k, c)
        if abs(d) <= ORIGIN_RTOL * max(1.0, abs(self.surface)):
            raise ParameterError(f"{self.description or 'the loop'}: the rest point lies on the surface "
                                 f"(xc = {self.surface:g}), so the loop cannot be normalised by its "
                                 "distance to it")
        return self._system(k, c, scale=abs(d))

    def _system(self, k: float, c: float, scale: float) -> PiecewiseAffineSystem:
        k, c = v.positive("k", k), v.nonnegative("c", c)
        z = self.equilibrium(k, c)
        d = self.surface - z[self.position]
        Mc = self.contact_matrix(k, c)
        f = self.force_input
        # field at z* + scale xi, divided by scale: the cell holding z* has no offset
        free_offset = (self.M @ z + self.m) / scale
        contact_offset = (Mc @ z + self.m - f * k * self.surface) / scale
        if self.discrete:
            free_offset = free_offset - z / scale
            contact_offset = contact_offset - z / scale
        in_contact = d < 0
        if in_contact:
            contact_offset = np.zeros(self.n)
        else:
            free_offset = np.zeros(self.n)
        if abs(d) <= ORIGIN_RTOL * max(1.0, abs(self.surface)):
            d, free_offset, contact_offset = 0.0, np.zeros(self.n), np.zeros(self.n)
        H = np.zeros((1, self.n + 1))
        H[0, self.position], H[0, self.n] = 1.0, -d / scale
        names = self.state_names or tuple(f"z{i + 1}" for i in range(self.n))
        prefix = "" if scale == 1.0 else f"(.)/{scale:.6g} "
        desc = (f"{self.description}; contact k = {k:g}, c = {c:g}; states {prefix}relative to "
                f"z* (arm at {z[self.position]:.6g})")
        return PiecewiseAffineSystem.from_hyperplanes(
            H, {(-1,): (self.M, free_offset), (1,): (Mc, contact_offset)},
            state_names=tuple(f"{s}~" for s in names), description=desc,
            labels={(-1,): "no contact", (1,): "contact"})

    def vertices(self, k_range: tuple[float, float], c_range: tuple[float, float] = (0.0, 0.0)
                 ) -> list[tuple[float, float]]:
        """The distinct corners (k, c) of a box, checked: 0 < kmin <= kmax, 0 <= cmin <= cmax."""
        kmin, kmax = _interval("k_range", k_range, positive=True)
        cmin, cmax = _interval("c_range", c_range, positive=False)
        return list(dict.fromkeys((kk, cc) for kk in (kmin, kmax) for cc in (cmin, cmax)))


def _interval(name: str, value: Any, *, positive: bool) -> tuple[float, float]:
    try:
        lo, hi = (float(x) for x in value)
    except (TypeError, ValueError):
        raise ParameterError(f"{name} = {value!r}: expected two numbers (low, high)") from None
    if not (math.isfinite(lo) and math.isfinite(hi)) or hi < lo or (lo <= 0 if positive else lo < 0):
        bound = "0 < low" if positive else "0 <= low"
        raise ParameterError(f"{name} = ({lo:g}, {hi:g}): expected finite {bound} <= high")
    return lo, hi


# --- the built-in laws -----------------------------------------------------------------

def impedance_contact_loop(model: Any, *, controller: str, Kc: float, K: float, D: float,
                           xc: float, xr: float, Ti: float | None = None,
                           lever_arm: float = 0.0) -> ContactLoop:
    """P (5.3) or PI (5.4) impedance control with true velocity, as (5.8)/(5.9), for any contact.

    ``lever_arm = 0`` (default) is the thesis' analysis model: the force reaches
    the controller only.  With ``lever_arm > 0`` it also loads the arm through
    ``model.B_load``.  At a given k, :meth:`ContactLoop.at` equals
    :func:`~forcekit.analysis.impedance_pwa`.
    """
    from ._impedance_pwa import _plant, integral_time

    A, b = _plant(model)
    if controller not in ("p", "pi"):
        raise ParameterError(f"controller = {controller!r}: expected 'p' or 'pi'")
    Kc, K, D = v.positive("Kc", Kc), v.positive("K", K), v.nonnegative("D", D)
    xc, xr = v.real("xc", xc), v.real("xr", xr)
    g = v.nonnegative("lever_arm", lever_arm)
    Ti = integral_time(controller, Ti)
    n = 4 if controller == "p" else 5
    bK = b * Kc
    M = np.zeros((n, n))
    M[:4, :4] = A
    M[:4, 0] -= bK * K
    M[:4, 1] -= bK * D
    m = np.zeros(n)
    m[:4] = bK * K * xr
    f = np.zeros(n)
    f[:4] = -bK + g * np.asarray(model.B_load, float).reshape(-1)
    if controller == "pi":
        M[:4, 4] = bK / Ti
        M[4, :2] = (-K, -D)
        m[4] = K * xr
        f[4] = -1.0
    names = ("x1", "x2", "x3", "x4") + (("x5",) if n == 5 else ())
    law = "P" if controller == "p" else f"PI (Ti = {Ti:g})"
    desc = (f"impedance control, {law}, Kc = {Kc:g}, K = {K:g}, D = {D:g}, xc = {xc:g}, xr = {xr:g}, "
            f"lever arm {g:g} (Henriksson 2000, eq. {'(5.8)' if n == 4 else '(5.9)'})")
    return ContactLoop(M, m, f, position=2, velocity=3, surface=xc, state_names=names, description=desc)


def observer_contact_loop(model: Any, feedback: Any, observer: Any, *, xc: float, xr: float,
                          force_scaling: float | None = None, lever_arm: float = 0.0,
                          observer_lever_arm: float | None = None) -> ContactLoop:
    """The observer-based law (6.8) with its observer (6.3), for any contact.

    States ``[x, xhat]``; at a given k, :meth:`ContactLoop.at` equals
    :func:`~forcekit.analysis.observer_impedance_pwa` with the same arguments.
    """
    A, B, C = (np.asarray(a, float) for a in (model.A, model.B, model.C))
    Bl = np.asarray(model.B_load, float).reshape(-1)
    if A.shape != (4, 4):
        raise ParameterError(f"model.A has shape {A.shape}: expected the two-mass layout (4, 4)")
    B, C = B.reshape(-1), C.reshape(-1)
    L, Ko = np.asarray(feedback.L, float).reshape(-1), np.asarray(observer.Ko, float).reshape(-1)
    xc, xr = v.real("xc", xc), v.real("xr", xr)
    c = feedback.c if force_scaling is None else v.nonnegative("force_scaling", force_scaling)
    g = v.nonnegative("lever_arm", lever_arm)
    g_o = observer.lever_arm if observer_lever_arm is None else v.nonnegative("observer_lever_arm",
                                                                              observer_lever_arm)
    M = np.zeros((8, 8))
    M[:4, :4] = A
    M[:4, 4:] = -np.outer(B, L)
    M[4:, :4] = np.outer(Ko, C)
    M[4:, 4:] = A - np.outer(Ko, C) - np.outer(B, L)
    servo = L[0] + L[2]
    m = np.concatenate([B * servo * xr, B * servo * xr])
    f = np.concatenate([g * Bl - c * B, g_o * Bl - c * B])
    names = ("x1", "x2", "x3", "x4", "xhat1", "xhat2", "xhat3", "xhat4")
    desc = (f"observer-based impedance control (6.8), K = {feedback.K:g}, D = {feedback.D:g}, "
            f"R = {feedback.R:g}, c = {c:g}, xc = {xc:g}, xr = {xr:g}, lever arm {g:g} (observer {g_o:g})")
    return ContactLoop(M, m, f, position=2, velocity=3, surface=xc, state_names=names, description=desc)
