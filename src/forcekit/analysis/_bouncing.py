"""Bouncing orbits of a contact loop: Newton's method on the return map at the exit surface.

A certificate that fails is inconclusive; a periodic orbit proves that the
rest point does not attract every trajectory.  :func:`bouncing_orbits`
searches the normalised loop ``loop.normalized(k, c)``
(:class:`~._contact_loop.ContactLoop`) for periodic orbits that leave the
contact once per period (or ``bounces`` times): fixed points of the return
map ``P`` of the exit surface

    S = {xi : h . xi + h0 = 0, leaving contact},

one free phase up to the next entry and one contact phase up to the next exit.
Each cell's flow is affine, so every phase is ``xi_bar(t) = expm(A_bar t)
xi_bar(0)`` on the augmented state; crossings are bracketed on a time grid of
step ``dt`` and located by Newton's method on the crossing time.  The
derivative of ``P`` is exact (Aizerman and Gantmacher 1958; Leine and
Nijmeijer 2004, sec. 7.3):

    DP = (I - f_c h^T / (h . f_c)) expm(A_c t_c) S expm(A_f t_f),
    S  = I + (f_c - f_f) h^T / (h . f_f)       (the saltation matrix at entry),

with the fields f at the entry (S) and exit points; S = I when the field is
continuous across the surface (no contact damping).  The multipliers of an
orbit are the eigenvalues of DP on the surface's tangent space: all inside the
unit circle, a stable orbit; one outside, a saddle (repelling in that
direction), which simulation from random states does not find.

The search: random exit states at amplitudes from 0.3 to 1000 times the
distance of the rest point to the surface (scaled coordinates of
:func:`~._lmi_matrices.state_scaling`), the return map iterated a few times
from each, the points closest to recurring (and apart from each other, so that
an attracting orbit does not take them all) taken as starts of a damped Newton
iteration, and every orbit found checked independently: the PWA flow
integrated over one period by LSODA (SciPy) must close, crossing the surface
exactly twice per bounce.  When both cell matrices are Hurwitz, every periodic
orbit crosses the surface (an affine flow with a Hurwitz matrix has none), so it
has an exit point on S.  Finding no orbit is evidence, never a proof: orbits
with phases longer than ``max_phase``, excursions shorter than ``dt`` and
orbits whose basin of Newton's method the starts miss are not seen.

References
----------
M. A. Aizerman and F. R. Gantmacher, "Determination of stability by linear
approximation of a periodic solution of a system of differential equations
with discontinuous right-hand sides", Quart. J. Mech. Appl. Math. 11(4), 1958
(the saltation matrix); R. I. Leine and H. Nijmeijer, *Dynamics and
Bifurcations of Non-Smooth Mechanical Systems*, Springer LNACM 18, 2004, ch. 7
(shooting for periodic solutions of non-smooth systems); Henriksson 2000,
eqs. (5.1) and (5.9).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np
from scipy import linalg

from .._core.errors import ParameterError
from ._contact_loop import ContactLoop

__all__ = ["BouncingOrbit", "BouncingSearch", "bouncing_orbits"]

#: Relative residual |P(y) - y| / max(1, |y|) at which Newton's method stops.
NEWTON_TOL = 1e-10
#: Steps of the time grid evaluated at once (powers of the one-step matrix).
CHUNK = 32
#: Largest closure error |x(T) - x(0)| / max(1, |x(0)|) of the independent integration.
CLOSURE_TOL = 1e-6


@dataclass(frozen=True, eq=False)
class BouncingOrbit:
    """A periodic orbit of the normalised loop that leaves the contact ``bounces`` times per period.

    Attributes
    ----------
    k, c : float
        The contact (N/rad, N s/rad).
    exit_state : ndarray (n,)
        The state ``xi = (z - z*) / |d|`` where the orbit leaves the contact.
    period : float
        Period (s).
    phases : tuple of float
        Durations (s) of the free and contact phases, in order (two per bounce).
    bounces : int
    multipliers : ndarray (n-1,) complex
        Eigenvalues of the return map's derivative on the exit surface.
    stable : bool
        Every multiplier inside the unit circle.
    closure_error : float
        ``|x(T) - x(0)| / max(1, |x(0)|)`` of the flow integrated by LSODA over one period.
    crossings : int
        Surface crossings of that integration (2 per bounce for a genuine orbit).
    verified : bool
        The integration closed (``closure_error <= CLOSURE_TOL``) with ``2 bounces`` crossings.
    """

    k: float
    c: float
    exit_state: np.ndarray
    period: float
    phases: tuple[float, ...]
    bounces: int
    multipliers: np.ndarray
    stable: bool
    closure_error: float = math.nan
    crossings: int = 0
    verified: bool = False

    def state(self, loop: ContactLoop) -> np.ndarray:
        """The exit state in the loop's own coordinates, ``z = z*(k, c) + |d(k, c)| xi``."""
        return loop.equilibrium(self.k, self.c) + abs(loop.distance(self.k, self.c)) * self.exit_state

    @property
    def largest_multiplier(self) -> float:
        """The largest modulus of a multiplier."""
        return float(np.max(np.abs(self.multipliers)))

    def to_dict(self) -> dict:
        """JSON-friendly mapping."""
        return {"k": self.k, "c": self.c, "exit_state": self.exit_state.tolist(), "period": self.period,
                "phases": list(self.phases), "bounces": self.bounces,
                "multipliers_abs": sorted(float(m) for m in np.abs(self.multipliers)),
                "largest_multiplier": self.largest_multiplier, "stable": self.stable,
                "closure_error": self.closure_error, "crossings": self.crossings,
                "verified": self.verified}


@dataclass(frozen=True, eq=False)
class BouncingSearch:
    """Outcome of :func:`bouncing_orbits` at one contact.

    Attributes
    ----------
    k, c : float
    orbits : tuple of BouncingOrbit
        Every verified orbit found (distinct), stable ones first.
    candidates : int
        Random exit states tried.
    returned : int
        Of those, how many came back to the exit surface within ``max_phase`` per phase.
    newton_starts : int
        Newton iterations started.
    seconds : float
    notes : tuple of str
    """

    k: float
    c: float
    orbits: tuple[BouncingOrbit, ...]
    candidates: int
    returned: int
    newton_starts: int
    seconds: float
    notes: tuple[str, ...] = field(default_factory=tuple)

    @property
    def stable(self) -> tuple[BouncingOrbit, ...]:
        return tuple(o for o in self.orbits if o.stable)

    @property
    def unstable(self) -> tuple[BouncingOrbit, ...]:
        return tuple(o for o in self.orbits if not o.stable)

    def to_dict(self) -> dict:
        return {"k": self.k, "c": self.c, "orbits": [o.to_dict() for o in self.orbits],
                "candidates": self.candidates, "returned": self.returned,
                "newton_starts": self.newton_starts, "seconds": self.seconds, "notes": list(self.notes)}


class _ReturnMap:
    """The exit-to-exit map of the normalised loop at one contact (batched, exact per cell)."""

    def __init__(self, loop: ContactLoop, k: float, c: float, dt: float, max_phase: float):
        system = loop.normalized(k, c)
        self.system = system
        self.n = n = system.n
        H = np.asarray(system.hyperplanes, float)[0]
        self.h = H[:n].copy()                          # surface h . x + h0 = 0, contact where > 0
        self.h0 = float(H[n])
        by_sign = {int(s[0]): cell for s, cell in zip(system.signs, system.cells)}
        self.free, self.contact = by_sign[-1], by_sign[1]
        self.keep = np.array([i for i in range(n) if i != int(np.argmax(np.abs(self.h)))])
        self.dt, self.steps = dt, int(math.ceil(max_phase / dt))
        self.Abar = {}
        self.step = {}
        self.modal = {}
        for name, cell in (("free", self.free), ("contact", self.contact)):
            Ab = np.zeros((n + 1, n + 1))
            Ab[:n, :n], Ab[:n, n] = cell.A, cell.a
            self.Abar[name] = Ab
            self.modal[name] = _Modal(Ab)
            self.step[name] = self.modal[name].matrix(dt)
        # the grid's steps in chunks: g at CHUNK steps for every row in one product
        self.powers = {}
        for name, E in self.step.items():
            P = [np.eye(n + 1)]
            for _ in range(CHUNK):
                P.append(E @ P[-1])
            self.powers[name] = np.stack(P)                     # (CHUNK + 1, n + 1, n + 1)
        # a sublevel set of a quadratic Lyapunov function of the contact cell inside the cell is
        # invariant: a contact phase that enters it never exits (it converges to the rest point)
        self.trap = None
        Ac = self.contact.A
        if not np.any(self.contact.a) and np.max(np.linalg.eigvals(Ac).real) < 0:
            P = linalg.solve_continuous_lyapunov(Ac.T, -np.eye(n))
            P = 0.5 * (P + P.T)
            level = self.h0 ** 2 / float(self.h @ np.linalg.solve(P, self.h))
            self.trap = (P, level)

    def tangent(self) -> np.ndarray:
        """d x / d y of :meth:`surface_point` (n, n-1)."""
        j = int(np.setdiff1d(np.arange(self.n), self.keep)[0])
        T = np.zeros((self.n, self.keep.size))
        T[self.keep, np.arange(self.keep.size)] = 1.0
        T[j] = -self.h[self.keep] / self.h[j]
        return T

    def reduced(self, DP: np.ndarray) -> np.ndarray:
        """The derivative of the return map in the surface coordinates ``keep`` ((n-1) x (n-1))."""
        return DP[self.keep] @ self.tangent()

    def field(self, name: str, X: np.ndarray) -> np.ndarray:
        cell = self.free if name == "free" else self.contact
        return X @ cell.A.T + cell.a

    def surface_point(self, Y: np.ndarray) -> np.ndarray:
        """States on the surface from the coordinates ``keep`` (the remaining one solved for)."""
        Y = np.atleast_2d(Y)
        X = np.zeros((Y.shape[0], self.n))
        X[:, self.keep] = Y
        j = int(np.setdiff1d(np.arange(self.n), self.keep)[0])
        X[:, j] = -(Y @ self.h[self.keep] + self.h0) / self.h[j]
        return X

    def phase(self, name: str, X: np.ndarray):
        """From surface points X (N, n) until the next crossing (into contact from 'free', out of it
        from 'contact').  Returns (points, durations, ok)."""
        N, n = X.shape[0], self.n
        up = name == "free"                                   # g = h . x + h0 rises into contact
        hb = np.append(self.h, self.h0)
        Pw = self.powers[name]
        hP = np.einsum("j,sjk->sk", hb, Pw[1:])               # g after 1..CHUNK steps: cur @ hP.T
        t_lo = np.full(N, np.nan)
        start = np.zeros((N, n + 1))
        cur = np.hstack([X, np.ones((N, 1))])
        active = np.arange(N)
        done_steps = 0
        while active.size and done_steps < self.steps:
            G = cur[active] @ hP.T                             # (rows, CHUNK)
            hit = (G >= 0) if up else (G <= 0)
            if done_steps == 0:
                bad = hit[:, 0].copy()                         # not leaving the surface: no phase
                hit[bad] = False
                keep = ~bad
            else:
                keep = np.ones(active.size, dtype=bool)
            has = hit.any(axis=1) & keep
            first = np.argmax(hit, axis=1)
            rows = active[has]
            if rows.size:
                j = first[has]                                 # crossing between steps j and j + 1
                t_lo[rows] = (done_steps + j) * self.dt
                start[rows] = np.einsum("rij,rj->ri", Pw[j], cur[rows])
            cont = keep & ~has
            active = active[cont]
            cur[active] = cur[active] @ Pw[CHUNK].T
            done_steps += CHUNK
            if not up and self.trap is not None and active.size:
                P, level = self.trap
                xs = cur[active, :n]
                active = active[np.einsum("ij,jk,ik->i", xs, P, xs) >= (1 - 1e-9) * level]
        ok = np.isfinite(t_lo)
        out = np.full((N, n), np.nan)
        dur = np.full(N, np.nan)
        modal = self.modal[name]
        for i in np.flatnonzero(ok):
            tau, x = modal.locate(start[i], hb, self.dt)
            out[i], dur[i] = x[:n], t_lo[i] + tau
        return out, dur, ok

    def __call__(self, X: np.ndarray, bounces: int = 1):
        """Exit points after ``bounces`` returns, the phase durations, and which rows returned."""
        X = np.atleast_2d(np.asarray(X, float))
        ok = np.ones(X.shape[0], dtype=bool)
        phases = []
        for _ in range(bounces):
            Xe, t1, ok1 = self.phase("free", X)
            ok &= ok1
            Xe[~ok] = 0.0
            Xx, t2, ok2 = self.phase("contact", Xe)
            ok &= ok2
            Xx[~ok] = 0.0
            phases += [t1, t2]
            X = Xx
        return X, phases, ok

    def derivative(self, x0: np.ndarray, bounces: int = 1):
        """The return map's value, durations and exact derivative at one exit point."""
        x = np.asarray(x0, float)[None, :]
        n = self.n
        D = np.eye(n)
        phases = []
        for _ in range(bounces):
            xe, t1, ok1 = self.phase("free", x)
            if not ok1[0]:
                return None
            Phi_f = self.modal["free"].matrix(t1[0])[:n, :n]
            ff, fc = self.field("free", xe)[0], self.field("contact", xe)[0]
            S_in = np.eye(n) + np.outer(fc - ff, self.h) / (self.h @ ff)
            xx, t2, ok2 = self.phase("contact", xe)
            if not ok2[0]:
                return None
            Phi_c = self.modal["contact"].matrix(t2[0])[:n, :n]
            fc_out, ff_out = self.field("contact", xx)[0], self.field("free", xx)[0]
            D = Phi_c @ S_in @ Phi_f @ D
            if len(phases) // 2 < bounces - 1:
                # a later bounce starts from the exit point into free space
                D = (np.eye(n) + np.outer(ff_out - fc_out, self.h) / (self.h @ fc_out)) @ D
            phases += [float(t1[0]), float(t2[0])]
            x = xx
        proj = np.eye(n) - np.outer(fc_out, self.h) / (self.h @ fc_out)
        return x[0], phases, proj @ D


class _Modal:
    """``expm(A_bar t) x_bar`` at any t from the eigendecomposition of A_bar (SciPy's expm if it is
    ill-conditioned), and the crossing time of ``hb . x_bar(t) = 0`` in a bracket."""

    def __init__(self, Ab: np.ndarray):
        self.Ab = Ab
        w, V = np.linalg.eig(Ab)
        self.exact = bool(np.linalg.cond(V) < 1e6)
        if self.exact:
            self.w, self.V, self.Vi = w, V, np.linalg.inv(V)

    def matrix(self, tau: float) -> np.ndarray:
        """expm(A_bar tau)."""
        if self.exact:
            return ((self.V * np.exp(self.w * tau)[None, :]) @ self.Vi).real
        return linalg.expm(self.Ab * tau)

    def at(self, xb: np.ndarray, tau: float) -> np.ndarray:
        if self.exact:
            return (self.V @ (np.exp(self.w * tau) * (self.Vi @ xb))).real
        return linalg.expm(self.Ab * tau) @ xb

    def locate(self, xb: np.ndarray, hb: np.ndarray, dt: float) -> tuple[float, np.ndarray]:
        """tau in [0, dt] with ``hb . x_bar(tau) = 0`` (a sign change in the bracket), and the point."""
        lo, hi = 0.0, dt
        g_lo = float(hb @ xb)
        tau = 0.5 * dt
        for _ in range(60):
            x = self.at(xb, tau)
            g = float(hb @ x)
            if g == 0.0:
                return tau, x
            if (g > 0) == (g_lo > 0):
                lo, g_lo = tau, g
            else:
                hi = tau
            dg = float(hb @ (self.Ab @ x))
            new = tau - g / dg if dg != 0.0 else 0.5 * (lo + hi)
            if not lo < new < hi:
                new = 0.5 * (lo + hi)
            converged = abs(new - tau) <= 1e-15 * max(1.0, tau) or hi - lo <= 1e-16
            tau = new
            if converged:
                break
        return tau, self.at(xb, tau)


#: Newton iterations at most, and the iteration by which the residual must have fallen below
#: NEWTON_NEAR (relative): near an orbit the iteration converges quadratically, far from one it
#: wanders, and a start that is not near one after that many steps is given up.
NEWTON_ITERATIONS = 40
NEWTON_PATIENCE = 12
NEWTON_NEAR = 1e-3


def _newton(rmap: _ReturnMap, x0: np.ndarray, bounces: int, iterations: int = NEWTON_ITERATIONS):
    """Damped Newton on P(y) - y over the surface coordinates; (x, phases, DP) or None."""
    keep = rmap.keep
    y = np.asarray(x0, float)[keep]
    for it in range(iterations):
        x = rmap.surface_point(y)[0]
        res = rmap.derivative(x, bounces)
        if res is None:
            return None
        px, phases, DP = res
        r = px[keep] - y
        scale = max(1.0, float(np.linalg.norm(y)))
        if np.linalg.norm(r) <= NEWTON_TOL * scale:
            return x, phases, DP
        if it >= NEWTON_PATIENCE and np.linalg.norm(r) > NEWTON_NEAR * scale:
            return None
        J = rmap.reduced(DP) - np.eye(keep.size)
        try:
            step = np.linalg.solve(J, -r)
        except np.linalg.LinAlgError:
            return None
        if not np.all(np.isfinite(step)):
            return None
        lam, accepted = 1.0, False
        while lam >= 1.0 / 64:
            yn = y + lam * step
            pn, _, okn = rmap(rmap.surface_point(yn), bounces)
            if okn[0] and np.linalg.norm(pn[0, keep] - yn) < (1 - 1e-4 * lam) * np.linalg.norm(r):
                accepted = True
                break
            lam *= 0.5
        if not accepted:
            return None
        y = yn
    return None


def _check_orbit(rmap: _ReturnMap, x0: np.ndarray, period: float) -> tuple[float, int]:
    """Closure error and surface crossings of the PWA flow over one period, by LSODA."""
    from scipy.integrate import solve_ivp

    h, h0 = rmap.h, rmap.h0

    def f(_, x):
        cell = rmap.contact if h @ x + h0 > 0 else rmap.free
        return cell.A @ x + cell.a

    sol = solve_ivp(f, (0.0, period), x0, method="LSODA", rtol=1e-11, atol=1e-12 * max(1.0, np.abs(x0).max()),
                    max_step=period / 4000)
    if not sol.success:
        return math.inf, 0
    g = h @ sol.y + h0
    # start and end lie on the surface (g = 0 up to rounding): count the sign changes between them
    s = np.sign(g[1:-1])
    s = s[s != 0]
    crossings = int(np.count_nonzero(s[1:] != s[:-1])) + 1   # + the return to the surface at T
    err = float(np.linalg.norm(sol.y[:, -1] - x0) / max(1.0, np.linalg.norm(x0)))
    return err, crossings


def bouncing_orbits(loop: ContactLoop, k: float, c: float = 0.0, *, candidates: int = 300,
                    bounces=(1,), iterations: int = 6, newton_starts: int = 10, guesses=(),
                    seed: int = 0, dt: float = 5e-4, max_phase: float = 2.0) -> BouncingSearch:
    """Search periodic orbits of the loop against (k, c) that leave the contact once (or more) per period.

    Parameters
    ----------
    loop : ContactLoop
        A continuous contact loop.
    k, c : float
        Contact stiffness (N/rad) > 0 and damping (N s/rad) >= 0.
    candidates : int
        Random exit states (amplitudes 0.3 to 1000 in the normalised coordinates).
    bounces : sequence of int
        Contact phases per period to look for (1: simple bouncing; 2: period-two orbits).
    iterations : int
        Returns computed from each candidate; the closest recurrence is a Newton start.
    newton_starts : int
        Newton iterations started per bounce count (the best recurrences), besides ``guesses``.
    guesses : sequence of array (n,)
        Exit states (normalised coordinates) to start Newton from as well, e.g. an
        orbit found at a neighbouring k (continuation).
    seed : int
        Seed of the candidates.
    dt : float
        Time grid (s) on which crossings are bracketed.
    max_phase : float
        Longest free or contact phase (s) followed.

    Returns
    -------
    BouncingSearch
        The verified orbits (none found is evidence, not proof, of their absence).

    Raises
    ------
    ParameterError
        Bad arguments or a sampled loop.

    References
    ----------
    Leine and Nijmeijer 2004, ch. 7; Aizerman and Gantmacher 1958.
    """
    if not isinstance(loop, ContactLoop):
        raise ParameterError(f"loop = {loop!r}: expected a ContactLoop")
    if loop.discrete:
        raise ParameterError(f"loop.sampling_period = {loop.sampling_period!r}: expected a continuous loop")
    for name, val, lo in (("candidates", candidates, 0), ("iterations", iterations, 1),
                          ("newton_starts", newton_starts, 0), ("seed", seed, 0)):
        if isinstance(val, bool) or not isinstance(val, (int, np.integer)) or val < lo:
            raise ParameterError(f"{name} = {val!r}: expected an integer >= {lo}")
    try:
        bounce_list = sorted({int(b) for b in bounces})
    except (TypeError, ValueError):
        raise ParameterError(f"bounces = {bounces!r}: expected integers >= 1") from None
    if not bounce_list or bounce_list[0] < 1:
        raise ParameterError(f"bounces = {bounces!r}: expected integers >= 1")
    for name, val in (("dt", dt), ("max_phase", max_phase)):
        if isinstance(val, bool) or not isinstance(val, (int, float)) or not 0 < val < math.inf:
            raise ParameterError(f"{name} = {val!r}: expected a positive number of seconds")
    if dt > max_phase:
        raise ParameterError(f"dt = {dt!r}: expected at most max_phase = {max_phase!r}")
    t0 = time.perf_counter()
    k, c = float(k), float(c)
    rmap = _ReturnMap(loop, k, c, float(dt), float(max_phase))
    n = rmap.n
    gs = [np.asarray(g, float) for g in guesses]
    for i, g in enumerate(gs):
        if g.shape != (n,) or not np.all(np.isfinite(g)):
            raise ParameterError(f"guesses[{i}]: expected {n} finite numbers (an exit state)")
    from ._lmi_matrices import state_scaling

    d = state_scaling(rmap.system, np.asarray(rmap.system.hyperplanes, float))[:n]
    rng = np.random.default_rng(seed)
    # random directions in the scaled coordinates (the cells' balanced units), log-spaced amplitudes
    Z = rng.standard_normal((candidates, n)) * d[None, :]
    Z /= np.maximum(np.linalg.norm(Z, axis=1, keepdims=True), 1e-300)
    amp = 10.0 ** rng.uniform(math.log10(0.3), 3.0, (candidates, 1))
    X = rmap.surface_point((amp * Z)[:, rmap.keep]) if candidates else np.zeros((0, n))
    # leave the contact: the normal velocity must be negative at the start (flip the velocity if not)
    if candidates:
        phi = rmap.field("contact", X) @ rmap.h
        X[phi >= 0, loop.velocity] *= -1.0
        X = rmap.surface_point(X[:, rmap.keep])
        X = X[rmap.field("contact", X) @ rmap.h < 0]
    returned = 0
    starts: list[tuple[int, np.ndarray]] = [(b, g) for b in bounce_list for g in gs]
    if X.shape[0]:
        seq = [X]
        alive = np.ones(X.shape[0], dtype=bool)
        for _ in range(iterations + max(bounce_list) - 1):
            nxt, _, ok = rmap(seq[-1], 1)
            alive &= ok
            nxt[~alive] = np.nan
            seq.append(nxt)
            if not np.any(alive):
                break
        ok1 = np.isfinite(seq[1]).all(axis=1) if len(seq) > 1 else np.zeros(X.shape[0], dtype=bool)
        returned = int(np.count_nonzero(ok1))
        for b in bounce_list:
            best = []
            for j in range(len(seq) - b):
                a, z = seq[j], seq[j + b]
                with np.errstate(invalid="ignore"):
                    r = np.linalg.norm(z - a, axis=1) / np.maximum(1.0, np.linalg.norm(a, axis=1))
                for i in np.flatnonzero(np.isfinite(r)):
                    best.append((float(r[i]), a[i]))
            best.sort(key=lambda t: t[0])
            starts += [(b, x) for x in _spread(best, newton_starts)]
    found: list[BouncingOrbit] = []
    for b, x0 in starts:
        res = _newton(rmap, rmap.surface_point(np.asarray(x0)[rmap.keep])[0], b)
        if res is None:
            continue
        x, phases, DP = res
        if any(o.bounces <= b and _same_orbit(rmap, o, x) for o in found):
            continue
        mult = np.linalg.eigvals(rmap.reduced(DP))
        period = float(sum(phases))
        err, crossings = _check_orbit(rmap, x, period)
        orbit = BouncingOrbit(k=k, c=c, exit_state=_frozen(x), period=period, phases=tuple(phases),
                              bounces=b, multipliers=_frozen(mult), stable=bool(np.max(np.abs(mult)) < 1),
                              closure_error=err, crossings=crossings,
                              verified=bool(err <= CLOSURE_TOL and crossings == 2 * b))
        if orbit.verified and not (b > 1 and _is_repeat(rmap, x, found)):
            found.append(orbit)
    found.sort(key=lambda o: (not o.stable, o.bounces, o.period))
    notes = (f"{returned} of {X.shape[0]} exit states returned to the exit surface within "
             f"{max_phase:g} s per phase; {len(starts)} Newton starts",)
    return BouncingSearch(k=k, c=c, orbits=tuple(found), candidates=int(X.shape[0]), returned=returned,
                          newton_starts=len(starts), seconds=time.perf_counter() - t0, notes=notes)


#: Newton starts closer than this (relative) to an earlier one are skipped: an attracting orbit
#: would otherwise take every start, hiding a saddle whose recurrences rank behind its own.
START_SPREAD = 0.1


def _spread(ranked, count: int) -> list:
    """The best-ranked points, each at least START_SPREAD (relative) away from those already taken."""
    taken: list[np.ndarray] = []
    for _, x in ranked:
        if len(taken) >= count:
            break
        if all(np.linalg.norm(x - y) > START_SPREAD * max(1.0, np.linalg.norm(y)) for y in taken):
            taken.append(x)
    return taken


def _frozen(a) -> np.ndarray:
    a = np.array(a)
    a.setflags(write=False)
    return a


def _same_orbit(rmap: _ReturnMap, orbit: BouncingOrbit, x: np.ndarray) -> bool:
    """x lies on the orbit: it is one of the orbit's exit points."""
    pts = [np.asarray(orbit.exit_state, float)]
    for _ in range(orbit.bounces - 1):
        nxt, _, ok = rmap(pts[-1][None, :], 1)
        if not ok[0]:
            break
        pts.append(nxt[0])
    return any(np.linalg.norm(x - p) <= 1e-6 * max(1.0, np.linalg.norm(p)) for p in pts)


def _is_repeat(rmap: _ReturnMap, x: np.ndarray, found) -> bool:
    """A multi-bounce solution that is a simpler orbit traversed several times."""
    nxt, _, ok = rmap(x[None, :], 1)
    return bool(ok[0] and np.linalg.norm(nxt[0] - x) <= 1e-6 * max(1.0, np.linalg.norm(x)))
