"""The thesis' stability results as report scenarios: sec. 5.4 and Fig 6.2.

``stability-5.4``
    The worked example of sec. 5.4: PI impedance control (5.4) with Kc = 0.02,
    Ti = 2, K = 5, D = 1 against the screen k = 5 N/rad (xc = 7, xr = 10) as the
    piecewise affine system (5.9).  Checks: every entry of the printed
    augmented matrix [A1 a1; 0 0] (6 x 6) and of A2 (5 x 5) reproduced (the
    thesis prints integers and 7.5, so the tolerance is rounding, 1e-9), and a
    piecewise-quadratic Lyapunov certificate found and verified (PWLTOOL's
    ``pqstab`` found one; its P1, P2 are one feasible point, not unique, so they
    are not compared).  A table of the cells is in the figure and in
    :meth:`StabilityOutcome.table`.

``popov-fig6.2``
    Observer-based impedance control (6.8) for K = 40, D = 1, R = 1000 and the
    contact nonlinearity of slope c k (k = 5 N/rad).  Checks: c = 0.005 (thesis,
    rtol 1 %); the margin, written as the bound (c k)/kmax <= 0.1 (the thesis:
    kmax "far above" c k, "a large stability margin"); and the two computations
    of kmax (refined frequency sweep, KYP/LMI) within 1 % of each other.  The
    figure is the Popov plot in the style of Fig 6.2.

References
----------
Henriksson 2000, sec. 5.4 (eq. (5.9) and the worked example), Appendix A and B.3
(PWLTOOL), sec. 6.3 and Figs 6.1-6.2; Johansson 1999, Thm 4.1.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..models import TwoMassJoint, irb2000_joint1
from ..studies import CheckResult, ScenarioOutcome
from ._figure_specs import FigureSpec

__all__ = ["PiecewiseQuadraticStudy", "PopovStudy", "StabilityOutcome", "THESIS_A1_BAR",
           "THESIS_A2"]

#: The augmented no-contact matrix [A1 a1; 0 0] printed in sec. 5.4 (Kc = 0.02, Ti = 2, K = 5,
#: D = 1, k = 5, xc = 7, xr = 10).
THESIS_A1_BAR = np.array([
    [0, 1, 0, 0, 0, 0],
    [-11546, -22, 11476, 2, 7, 105],
    [0, 0, 0, 1, 0, 0],
    [8445, 2, -8445, -9, 0, 0],
    [-5, -1, 0, 0, 0, 7.5],
    [0, 0, 0, 0, 0, 0],
], dtype=float)
#: The contact matrix A2 printed in sec. 5.4 (a2 = 0: the origin is in the contact cell).
THESIS_A2 = np.array([
    [0, 1, 0, 0, 0],
    [-11546, -22, 11406, 2, 7],
    [0, 0, 0, 1, 0],
    [8445, 2, -8445, -9, 0],
    [-5, -1, -5, 0, 0],
], dtype=float)
_ENTRY_ATOL = 1e-9


@dataclass(frozen=True, eq=False)
class StabilityOutcome(ScenarioOutcome):
    """A stability scenario's outcome: checks, figure, notes and a table.

    ``rows`` are the table's rows (plain values); ``details`` the computed objects
    (the certificate or the Popov analysis).
    """

    notes: str = ""
    rows: tuple[dict[str, Any], ...] = ()
    details: Any = None

    def table(self) -> list[dict[str, Any]]:
        return [dict(r) for r in self.rows]


def _entry_checks(name: str, scenario: str, computed: np.ndarray, printed: np.ndarray,
                  source: str) -> list[CheckResult]:
    checks = []
    for (i, j), thesis in np.ndenumerate(printed):
        value = float(computed[i, j]) if computed.shape == printed.shape else math.nan
        checks.append(CheckResult(
            id=f"{name}[{i + 1},{j + 1}]", scenario=scenario, quantity=f"entry ({i + 1},{j + 1}) of {name}",
            value=value, thesis=float(thesis), tolerance={"atol": _ENTRY_ATOL},
            passed=bool(math.isfinite(value) and abs(value - thesis) <= _ENTRY_ATOL), source=source))
    return checks


def _cell_matrices(system) -> tuple[Any, Any]:
    """(no-contact cell, contact cell) of the impedance PWA system: the contact cell holds the origin."""
    cells = list(system.cells)
    with_origin = [c for c in cells if c.contains_origin]
    contact = with_origin[0] if with_origin else cells[-1]
    free = [c for c in cells if c is not contact][0]
    return free, contact


@dataclass(frozen=True)
class PiecewiseQuadraticStudy:
    """The worked example of sec. 5.4 (registered as ``stability-5.4``).

    Parameters
    ----------
    Kc, Ti, K, D : float
        PI impedance control (5.4); the example: 0.02, 2, 5, 1.
    k, xc, xr : float
        Screen stiffness (N/rad), surface and reference (rad): 5, 7, 10.
    method : {'piecewise', 'quadratic'}
        The certificate sought (the thesis: piecewise quadratic, ``pqstab``).
    solver : str
        CVXPY solver of the LMIs.
    model : TwoMassJoint
        Eq. (4.7).
    """

    Kc: float = 0.02
    Ti: float = 2.0
    K: float = 5.0
    D: float = 1.0
    k: float = 5.0
    xc: float = 7.0
    xr: float = 10.0
    method: str = "piecewise"
    solver: str = "CLARABEL"
    model: TwoMassJoint = field(default_factory=irb2000_joint1)
    name: str = "stability-5.4"
    title: str = "Piecewise-quadratic Lyapunov certificate of PI impedance control (5.9)"
    source: str = "Henriksson 2000, sec. 5.4 (eq. (5.9), worked example), Appendix A, B.3"
    run_count: int = 1

    def system(self):
        from ..analysis import impedance_pwa

        return impedance_pwa(self.model, controller="pi", Kc=self.Kc, K=self.K, D=self.D, k=self.k,
                             xc=self.xc, xr=self.xr, Ti=self.Ti)

    def trajectory(self, system, cert, duration: float = 20.0) -> dict[str, np.ndarray]:
        """The flow of (5.9) from rest at x = 0 (x~ = -x_inf), and V along it."""
        from scipy.integrate import solve_ivp

        from ..analysis import contact_equilibrium

        x_inf = contact_equilibrium(self.K, self.k, self.xc, self.xr)
        x0 = np.zeros(system.n)
        x0[0] = x0[2] = -x_inf
        t = np.linspace(0.0, duration, 2001)
        sol = solve_ivp(lambda _, x: system.flow(x), (0.0, duration), x0, method="LSODA", t_eval=t,
                        rtol=1e-8, atol=1e-10, max_step=0.01)
        return {"t": sol.t, "x3": sol.y[2] + x_inf, "V": np.asarray(cert.value(sol.y.T)),
                "xc": self.xc, "x_inf": x_inf}

    def run(self, progress: Callable[[int], Any] | None = None) -> StabilityOutcome:
        from ..analysis import certify
        from ._map_points import is_certified

        system = self.system()
        free, contact = _cell_matrices(system)
        A1, a1 = np.asarray(free.A, float), np.asarray(free.a, float)
        n = A1.shape[0]
        A1_bar = np.zeros((n + 1, n + 1))
        A1_bar[:n, :n], A1_bar[:n, n] = A1, a1
        src = "Henriksson 2000, sec. 5.4, the printed matrices of the worked example"
        checks = _entry_checks("A1bar", self.name, A1_bar, THESIS_A1_BAR, src)
        checks += _entry_checks("A2", self.name, np.asarray(contact.A, float), THESIS_A2, src)
        checks.append(CheckResult(
            id="a2 = 0", scenario=self.name, quantity="max |a2| (the origin is in the contact cell)",
            value=float(np.abs(np.asarray(contact.a, float)).max()), thesis=0.0,
            tolerance={"atol": _ENTRY_ATOL},
            passed=bool(np.abs(np.asarray(contact.a, float)).max() <= _ENTRY_ATOL), source=src))
        cert = certify(system, method=self.method, solver=self.solver)
        ok = is_certified(cert)
        checks.append(CheckResult(
            id=f"{self.method}-quadratic certificate found and verified", scenario=self.name,
            quantity=f"certificate status {cert.status!r}, verification passed (1 = yes)",
            value=1.0 if ok else 0.0, thesis=1.0, tolerance={"atol": 0.0}, passed=bool(ok),
            source="Henriksson 2000, sec. 5.4: PWLTOOL's pqstab finds a piecewise quadratic "
                   "Lyapunov function (Johansson 1999, Thm 4.1)"))
        rows = tuple(_cell_row(c) for c in system.cells)
        traj = self.trajectory(system, cert) if ok else None
        if traj is not None:
            rise = float(np.max(np.diff(traj["V"]) / traj["V"][:-1]))
            checks.append(CheckResult(
                id="V decreases along the trajectory from rest", scenario=self.name,
                quantity="largest relative increase of V between output samples of the PWA flow",
                value=rise, thesis=None, tolerance={"bound": 1e-6}, passed=bool(rise <= 1e-6),
                source="Theorem A.1 (a second check of the certificate: the flow of (5.9) from rest "
                       "at x = 0, integrated by LSODA, as Fig 5.4's start)", unit="fraction",
                status="consistency", reason="the certificate checked against the integrated flow"))
        rate = self._decay_rate_checks(system, contact, checks) if ok else None
        robust = self._robust_checks(checks)
        if progress is not None:
            progress(1)
        notes = (f"Cells of (5.9): {len(rows)}; certificate {cert.status} by the {cert.method} method "
                 f"in {getattr(cert, 'solve_seconds', float('nan')):.3g} s"
                 + (f", {cert.refinements} refinement(s)" if getattr(cert, "refinements", None) else "")
                 + ". The thesis' P1, P2 are one feasible point of the LMIs and are not compared."
                 + (f" Largest certified decay rate: dV/dt <= -{rate:.4g} V (V halves every "
                    f"{np.log(2) / rate:.3g} s); the thesis gives no rate." if rate else "")
                 + f" {robust}")
        return StabilityOutcome(
            name=self.name, title=self.title, source=self.source, runs=(), checks=tuple(checks),
            figures=(FigureSpec(self.name, "pwa-cells", {
                "rows": rows, "trajectory": traj,
                "title": f"Cells of (5.9): Kc = {self.Kc:g}, Ti = {self.Ti:g}, K = {self.K:g}, "
                         f"D = {self.D:g}, k = {self.k:g}; certificate: {cert.status}",
                "names": system.state_names}),),
            notes=notes, rows=rows, details=cert)


    #: The stiffness range of the robust check (N/rad) and the search's tolerance.
    robust_k_range: tuple[float, float] = (1.0, 500.0)

    def _robust_checks(self, checks: list) -> str:
        """One Lyapunov function for k in [1, 500], and the largest certified kmax from k = 1."""
        from ..analysis import certify_robust, impedance_contact_loop, max_certified_k

        loop = impedance_contact_loop(self.model, controller="pi", Kc=self.Kc, K=self.K, D=self.D,
                                      xc=self.xc, xr=self.xr, Ti=self.Ti)
        kmin, kmax = self.robust_k_range
        cert = certify_robust(loop, (kmin, kmax), method=self.method, solver=self.solver)
        reason = cert.reason
        if not cert.certified:
            reason += self._recession_reason(loop, kmin, kmax)
        src = ("Johansson 1999, Thm 4.1 at the corners of the stiffness interval (Boyd et al. 1994, "
               "sec. 5.1); the loop (5.9) normalised by its distance to the surface")
        checks.append(CheckResult(
            id=f"one Lyapunov function for k in [{kmin:g}, {kmax:g}]", scenario=self.name,
            quantity=f"one Lyapunov function for every k in [{kmin:g}, {kmax:g}] N/rad, verified (1 = yes)",
            value=1.0 if cert.certified else 0.0, thesis=None, tolerance={"min": 1.0},
            passed=bool(cert.certified), source=src,
            status="consistency" if cert.certified else "not-reproduced",
            reason=reason))
        # refine=0 keeps the bisection to a few seconds; refinements move kmax little here
        search = max_certified_k(loop, kmin, k_upper=kmax, refine=0, method=self.method,
                                 solver=self.solver)
        ok = math.isfinite(search.k_max) and search.certificate.certified
        checks.append(CheckResult(
            id=f"largest certified kmax from k = {kmin:g}", scenario=self.name,
            quantity=(f"largest kmax (N/rad) with one verified Lyapunov function for k in [{kmin:g}, kmax], "
                      f"bisection to 1 %; the contact cell's Hurwitz limit {search.hurwitz_limit:.6g} "
                      "N/rad beside it"),
            value=float(search.k_max), thesis=None, tolerance={"bound": float(search.hurwitz_limit)},
            passed=bool(ok and search.k_max < search.hurwitz_limit), source=src, unit="N/rad",
            other=f"Hurwitz limit {search.hurwitz_limit:.6g} N/rad; not certified at "
                  f"{search.k_failed:.6g} N/rad",
            status="consistency",
            reason=("a certified kmax must lie below the Hurwitz limit (the rest point is inside the "
                    "contact cell); the gap is the price of one function for the whole interval: "
                    + (search.certificate.reason if not ok else
                       f"[{kmin:g}, {search.k_failed:.6g}] is not certified")) ))
        bouncing = self._bouncing_checks(loop, checks)
        cover = self._cover_check(loop, kmin, kmax, bouncing, checks)
        quartic = self._polynomial_cover_check(loop, kmin, kmax, checks)
        return (f"Robust: k in [{kmin:g}, {kmax:g}] {cert.status} ({cert.reason}); the largest interval "
                f"[{kmin:g}, kmax] with one Lyapunov function has kmax = {search.k_max:.4g} N/rad "
                f"(Hurwitz limit of the contact cell {search.hurwitz_limit:.4g} N/rad).") + cover + bouncing \
            + quartic

    #: Degree of the piecewise polynomial Lyapunov functions of the robust check by sum of squares.
    polynomial_degree: int = 4

    def _polynomial_cover_check(self, loop, kmin: float, kmax: float, checks: list) -> str:
        """Every constant k in [kmin, kmax] by pieces, one verified quartic Lyapunov function each."""
        from ..analysis import certify_robust

        d = self.polynomial_degree
        cover = certify_robust(loop, (kmin, kmax), method="polynomial", degree=d, solver=self.solver,
                               max_pieces=self.cover_pieces)
        done = [p for p in cover.pieces if p.certified] or ([cover] if cover.certified else [])
        top = kmax if cover.certified else max((p.k_range[1] for p in done), default=math.nan)
        checks.append(CheckResult(
            # (no "certificate" in the id: that word marks the single-k check of this study)
            id=f"robust over k in [{kmin:g}, {kmax:g}] by {'quartic' if d == 4 else f'degree-{d}'} "
               "Lyapunov functions",
            scenario=self.name,
            quantity=(f"a robust certificate over k in [{kmin:g}, {kmax:g}]: upper end (N/rad) of the "
                      f"interval from k = {kmin:g} covered by up to "
                      f"{self.cover_pieces} pieces, each with one verified continuous piecewise "
                      f"polynomial Lyapunov function of degree {d} (sum of squares)"),
            value=float(top), thesis=None, tolerance={"min": float(kmax)}, passed=bool(cover.certified),
            source=("sum of squares (Parrilo 2000; Papachristodoulou and Prajna 2002), piecewise "
                    "polynomial functions of the two cells (Prajna and Papachristodoulou 2003) at the "
                    "ends of every piece; a cover proves every constant stiffness in it"),
            unit="N/rad", other=f"{len(done)} pieces certified",
            status="consistency" if cover.certified else "not-reproduced", reason=cover.reason))
        return (f" Cover by quartic Lyapunov functions (sum of squares): {cover.status} ({len(done)} "
                f"pieces, up to k = {top:.4g} N/rad).")

    #: Pieces of the cover of the robust interval (one Lyapunov function each).
    cover_pieces: int = 16
    #: Stiffnesses (N/rad) searched for bouncing orbits above the certified range, and the fold bracket.
    bouncing_k: tuple[float, ...] = (470.0, 500.0, 550.0, 600.0, 650.0)
    bouncing_orbit_k: float = 700.0
    bouncing_candidates: int = 200
    fold_bracket: tuple[float, float] = (660.0, 661.0)

    def _cover_check(self, loop, kmin: float, kmax: float, bouncing: str, checks: list) -> str:
        """Every constant k in [kmin, kmax] by pieces, one verified Lyapunov function each."""
        from ..analysis import certify_robust

        cover = certify_robust(loop, (kmin, kmax), method=self.method, solver=self.solver, refine=0,
                               max_pieces=self.cover_pieces)
        done = [p for p in cover.pieces if p.certified]
        top = max((p.k_range[1] for p in done), default=math.nan) if not cover.certified else kmax
        ok = bool(cover.certified)
        why = cover.reason
        if not ok and done:
            # the top of the last certified piece is certified alone; is the failing piece's top?
            lo, hi = done[-1].k_range[1], cover.pieces[-1].k_range[1]
            alone = certify_robust(loop, (hi, hi), method=self.method, solver=self.solver, refine=0)
            why += (f"; a piece needs a function at each of its ends, and at a single k the two-cell LMIs are "
                    f"certified at {lo:.5g} N/rad and {'also' if alone.certified else 'not'} at {hi:.5g} N/rad"
                    + (f". {bouncing.strip()}" if bouncing else ""))
        checks.append(CheckResult(
            id=f"every constant k in [{kmin:g}, {kmax:g}] by pieces", scenario=self.name,
            quantity=(f"upper end (N/rad) of the interval from k = {kmin:g} covered by up to "
                      f"{self.cover_pieces} pieces, each with its own verified Lyapunov function"),
            value=float(top), thesis=None, tolerance={"min": float(kmax)}, passed=ok,
            source=("Johansson 1999, Thm 4.1 at the ends of every piece (Boyd et al. 1994, sec. 5.1); a "
                    "cover proves every constant stiffness in it, not a stiffness that changes in time"),
            unit="N/rad", other=f"{len(done)} pieces certified",
            status="consistency" if ok else "not-reproduced", reason=why))
        return f" Cover by pieces: {cover.status} ({len(done)} pieces, up to k = {top:.4g} N/rad)."

    def _bouncing_checks(self, loop, checks: list) -> str:
        """Bouncing orbits above the certified range: none found below the fold, the pair above it."""
        from ..analysis import bouncing_orbits

        src = ("Newton's method on the return map at the exit surface of (5.9), exact derivative with the "
               "saltation matrix (Leine and Nijmeijer 2004, ch. 7; Aizerman and Gantmacher 1958); each orbit "
               "checked by integrating the loop over its period (LSODA)")
        k_orb = self.bouncing_orbit_k
        above = bouncing_orbits(loop, k_orb, candidates=100, newton_starts=5)
        stable = above.stable[0] if above.stable else None
        checks.append(CheckResult(
            id=f"a stable bouncing orbit at k = {k_orb:g} N/rad", scenario=self.name,
            quantity=f"largest multiplier modulus of a stable bouncing orbit found at k = {k_orb:g} N/rad",
            value=stable.largest_multiplier if stable is not None else math.nan, thesis=None,
            tolerance={"bound": 1.0}, passed=stable is not None and stable.largest_multiplier < 1,
            source=src, other=(f"period {stable.period:.4g} s; saddle orbits found: {len(above.unstable)}"
                               if stable is not None else "none found"),
            status="consistency",
            reason=(f"the contact cell is Hurwitz at k = {k_orb:g} N/rad (largest real part "
                    f"{float(np.max(np.linalg.eigvals(loop.contact_matrix(k_orb)).real)):.3g} 1/s), yet the loop "
                    "bounces on the surface: an orbit that attracts, beside the rest point that attracts too")))
        lo, hi = self.fold_bracket
        near = bouncing_orbits(loop, hi, candidates=0, guesses=[o.exit_state for o in above.orbits])
        below = bouncing_orbits(loop, lo, candidates=0, guesses=[o.exit_state for o in near.orbits])
        pair = len(near.stable) >= 1 and len(near.unstable) >= 1
        checks.append(CheckResult(
            id="the bouncing orbits are born in a fold", scenario=self.name,
            quantity=(f"orbits continued from k = {k_orb:g} down to k = {hi:g} N/rad (a stable one and a "
                      f"saddle expected) minus those continued on to {lo:g} N/rad (none expected)"),
            value=float(len(near.orbits) - len(below.orbits)), thesis=None, tolerance={"min": 2.0},
            passed=bool(pair and not below.orbits), source=src, unit="orbits",
            other=(f"saddle multiplier {near.unstable[0].largest_multiplier:.3g} at {hi:g} N/rad"
                   if near.unstable else "no saddle"),
            status="consistency",
            reason=("a stable orbit and a saddle that meet and vanish between the two stiffnesses (the "
                    "saddle's multiplier tends to 1): below the fold no bouncing orbit of this family")))
        counts = {}
        for k in self.bouncing_k:
            found = bouncing_orbits(loop, k, candidates=self.bouncing_candidates, newton_starts=8)
            counts[k] = (len(found.orbits), found.returned, found.candidates)
        total = sum(c[0] for c in counts.values())
        ks = ", ".join(f"{k:g}" for k in self.bouncing_k)
        checks.append(CheckResult(
            id="no bouncing orbit found between the certified range and the fold", scenario=self.name,
            quantity=f"bouncing orbits (stable or saddle) found at k = {ks} N/rad",
            value=float(total), thesis=None, tolerance={"bound": 0.0}, passed=total == 0, source=src,
            unit="orbits", other="; ".join(f"k = {k:g}: {r} of {m} exit states returned"
                                           for k, (_, r, m) in counts.items()),
            status="consistency",
            reason=("evidence, not proof: no periodic orbit leaving the contact once per period was found, so the "
                    "gap between the certified stiffnesses and the fold is most likely the conservatism of the "
                    "piecewise quadratic certificates, not instability")))
        return (f" Bouncing orbits: none found at k = {ks} N/rad; a stable one and a saddle at {k_orb:g} "
                f"N/rad, born in a fold between {lo:g} and {hi:g} N/rad." if total == 0 and pair else
                f" Bouncing orbits found at k = {ks} N/rad: {total}.")

    def _recession_reason(self, loop, kmin: float, kmax: float) -> str:
        """Why no cover by pieces reaches kmax either, when the loop's part at infinity says so."""
        from ..analysis import recession_limit

        found = recession_limit(loop, kmin, kmax, method=self.method, solver=self.solver, rel_tol=1e-2)
        if found is None:
            return ""
        lo, hi = found
        return (f"; nor can pieces on the two-cell partition reach {kmax:g}: at the single k = "
                f"{hi:.4g} N/rad its LMIs are already infeasible, because their part at infinity, the LMIs "
                "of the conewise linear loop (free matrix | contact matrix, split at the surface, no "
                f"offsets), is (certified at k = {lo:.4g}, infeasible at {hi:.4g}); a refinement "
                "through the rest point must make that loop's LMIs feasible on its cones (necessary, "
                "not sufficient)")

    def _decay_rate_checks(self, system, contact, checks: list) -> float | None:
        """The largest certified decay rate against the contact cell's bound, and along the flow."""
        from ..analysis import max_decay_rate

        bound = -2.0 * float(np.linalg.eigvals(np.asarray(contact.A, float)).real.max())
        search = max_decay_rate(system, self.method, solver=self.solver)
        if not search.certified:
            return None
        ratio = search.alpha / bound
        checks.append(CheckResult(
            id="certified decay rate near its bound", scenario=self.name,
            quantity="largest certified alpha (dV/dt <= -alpha V) over -2 max Re eig(A2)",
            value=float(ratio), thesis=None, tolerance={"min": 0.97, "max": 1.0},
            passed=bool(0.97 <= ratio <= 1.0),
            source="The contact cell holds the equilibrium in its interior, so no V can decay "
                   "faster than its slowest mode allows; bisection on the LMIs' decay rate "
                   "(Boyd et al. 1994, sec. 5.1.1)", status="consistency",
            reason="the thesis gives no decay rate: the LMIs' rate against the contact cell's bound"))
        traj = self.trajectory(system, search.certificate)
        V, t = traj["V"], traj["t"]
        excess = float(np.max(np.log(V / V[0]) + search.alpha * t))
        checks.append(CheckResult(
            id="V(t) <= exp(-alpha t) V(0) along the trajectory from rest", scenario=self.name,
            quantity="largest log(V(t) / V(0)) + alpha t on the PWA flow",
            value=excess, thesis=None, tolerance={"bound": 1e-6}, passed=bool(excess <= 1e-6),
            source="The decay-rate certificate checked on the flow of (5.9), integrated by LSODA",
            status="consistency", reason="the decay-rate certificate against the integrated flow"))
        return float(search.alpha)


def _cell_row(cell) -> dict[str, Any]:
    G, g = np.atleast_2d(np.asarray(cell.G, float)), np.asarray(cell.g, float).ravel()
    return {"label": str(getattr(cell, "label", "")), "A": np.asarray(cell.A, float).tolist(),
            "a": np.asarray(cell.a, float).tolist(), "G": G.tolist(), "g": g.tolist()}


@dataclass(frozen=True)
class PopovStudy:
    """The Popov analysis of Fig 6.2 (registered as ``popov-fig6.2``).

    Parameters
    ----------
    K, D, R, q3, q4 : float
        LQR weights (6.1)-(6.2); Fig 6.2: K = 40, D = 1, R = 1000.
    k : float
        Screen stiffness (N/rad), 5.
    thesis_c : float
        The thesis' c (sec. 6.3: 0.005).
    margin_bound : float
        The bound on (c k)/kmax; 0.1 means kmax at least ten times c k.
    agreement : float
        Largest relative difference between the sweep and the LMI.
    solver : str
    model : TwoMassJoint
    """

    K: float = 40.0
    D: float = 1.0
    R: float = 1000.0
    q3: float = 0.01
    q4: float = 0.01
    k: float = 5.0
    thesis_c: float = 0.005
    margin_bound: float = 0.1
    agreement: float = 0.01
    solver: str = "CLARABEL"
    model: TwoMassJoint = field(default_factory=irb2000_joint1)
    name: str = "popov-fig6.2"
    title: str = "Popov criterion for the contact loop of observer-based impedance control (6.8)"
    source: str = "Henriksson 2000, sec. 6.3, Figs 6.1-6.2"
    run_count: int = 1

    def run(self, progress: Callable[[int], Any] | None = None) -> StabilityOutcome:
        from ..analysis import impedance_popov

        res = impedance_popov(self.model, self.K, self.D, self.R, self.q3, self.q4, k=self.k,
                              solver=self.solver)
        a = res.analysis
        ratio = res.slope / res.kmax if res.kmax > 0 else math.inf
        checks = (
            CheckResult(id="c = (l1 + l3)/K", scenario=self.name, quantity="force scaling c (Nm/N)",
                        value=res.c, thesis=self.thesis_c, tolerance={"rtol": 0.01},
                        passed=abs(res.c - self.thesis_c) <= 0.01 * self.thesis_c,
                        source="Henriksson 2000, sec. 6.3: 'In this case we get c = 0.005'",
                        unit="Nm/N"),
            CheckResult(id=f"(c k)/kmax <= {self.margin_bound:g}", scenario=self.name,
                        quantity=f"contact slope c k = {res.slope:.4g} over kmax = {res.kmax:.4g}",
                        value=ratio, thesis=None, tolerance={"bound": self.margin_bound},
                        passed=bool(math.isfinite(ratio) and ratio <= self.margin_bound),
                        source="Henriksson 2000, sec. 6.3 and Fig 6.2: kmax far above c k, 'a large "
                               "stability margin' (bound of this reproduction)",
                        status="assumption",
                        assumption="'far above' read as kmax at least ten times c k; the thesis "
                                   "prints the plot, not the number"),
            CheckResult(id="kmax: sweep vs LMI", scenario=self.name,
                        quantity="|kmax_sweep - kmax_lmi| / kmax_sweep",
                        value=a.relative_difference, thesis=None, tolerance={"bound": self.agreement},
                        passed=bool(a.status != "numerical trouble"
                                    and a.relative_difference <= self.agreement),
                        source="two computations of the Popov limit (refined frequency sweep; KYP/LMI "
                               "with CVXPY and Clarabel)", unit="fraction", status="consistency",
                        reason="two computations of the same limit agree; not a thesis number"),
        )
        if progress is not None:
            progress(1)
        rows = ({"quantity": "c (Nm/N)", "value": res.c}, {"quantity": "c k", "value": res.slope},
                {"quantity": "kmax (sweep)", "value": a.sweep.kmax},
                {"quantity": "kmax (LMI)", "value": a.lmi.kmax if a.lmi else None},
                {"quantity": "multiplier q (s)", "value": a.multiplier},
                {"quantity": "circle criterion kmax", "value": a.circle.kmax},
                {"quantity": "linear-gain (Hurwitz) limit", "value": a.hurwitz})
        notes = (f"kmax = {res.kmax:.4g} with Popov multiplier q = {res.multiplier:.4g} s (the Popov "
                 f"line touches the curve at {', '.join(f'{w:.4g}' for w in a.sweep.critical_frequencies)} "
                 f"rad/s); c k = {res.slope:.4g}, so kmax/(c k) = {res.margin:.3g}. Circle criterion: "
                 f"{a.circle.kmax:.4g}; linear gains stay stable up to {a.hurwitz:.4g}. Sweep and LMI "
                 f"differ by {a.relative_difference:.2g} (relative).")
        return StabilityOutcome(name=self.name, title=self.title, source=self.source, runs=(),
                                checks=checks, figures=(FigureSpec(self.name, "popov", {"result": res}),),
                                notes=notes, rows=rows, details=res)
