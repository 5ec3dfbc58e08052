"""The robust search and its independent check with a piecewise polynomial V (``method='polynomial'``).

:func:`one_polynomial` is :func:`~._robust.certify_robust`'s search for one box
(the Hurwitz scan and the switching witness have already been done by the
caller): the SOS program of :mod:`._sos` at the box's corners, solved with the
chosen solver (no fallback), and the verification, from the returned
V and Gram matrices alone:

1. every SOS identity recomputed in NumPy, its coefficient residual absorbed
   into the Gram matrix, whose smallest eigenvalue must clear
   ``GRAM_TOLERANCE`` times its norm (:func:`~._sos.check_identities`), and the
   quadratic part of V a Lyapunov matrix of the rest cell at every corner;
2. ``V > 0`` and ``dV/dt < 0`` at states sampled in both cells of
   ``loop.normalized(k, c)`` at the corners and at random k inside the box,
   dV/dt from V's gradient and the system's own cells; V continuous on the
   surface;
3. V decreasing along simulated trajectories of the loop (starts far out in
   free space, at the corners and inside the box), crossing the surface;
4. the contact cell Hurwitz on a grid of the box.

``certified`` only if all of it passes.

References
----------
Parrilo 2000; Papachristodoulou and Prajna, CDC 2002; Prajna and
Papachristodoulou, ACC 2003 (see :mod:`._sos`).
"""

from __future__ import annotations

import math
import time

import numpy as np

from ._lyapunov import _margin
from ._robust import INTERIOR_POINTS, RobustCertificate, RobustVerification, _hurwitz_scan
from ._sos import check_identities, sample_points, sampled_decrease, solve_sos, trajectory_decrease
from ._verify import DEFAULT_TOLERANCE, Verification

__all__ = ["one_polynomial"]

#: Simulated trajectories per checked stiffness (corners and one inside the box).
TRAJECTORIES = 2


def _sampled_verification(V, system, records: dict, samples: int, rng) -> Verification:
    t0 = time.perf_counter()
    Y = sample_points(system.n, samples, rng)
    vmin, dmax, cont = sampled_decrease(V, system, Y)
    notes = [f"{name}: smallest eigenvalue {rec['eigenvalues'][0]:.3g} (threshold {rec['threshold']:.3g})"
             if rec["sense"] == "> 0" else
             f"{name}: largest eigenvalue {rec['eigenvalues'][-1]:.3g} (threshold {-rec['threshold']:.3g})"
             for name, rec in records.items() if not rec["passed"]]
    if not vmin > 0:
        notes.append(f"V <= 0 at a sampled state (smallest V/|y|^2 = {vmin:.3g})")
    if not dmax < 0:
        notes.append(f"dV/dt >= 0 at a sampled state (largest dV/dt/|y|^2 = {dmax:.3g})")
    if not cont <= 1e-6:
        notes.append(f"V is not continuous on the surface (relative mismatch {cont:.3g})")
    passed = not notes
    return Verification(passed=passed, lmi_eigenvalues=records, continuity_error=cont, sampled_V_min=vmin,
                        sampled_dV_max=dmax, samples=int(Y.shape[0]), tolerance=DEFAULT_TOLERANCE,
                        notes=tuple(notes), seconds=time.perf_counter() - t0)


def _starts(loop, system, rng, count: int) -> np.ndarray:
    """Starts in free space beyond the surface's far side, with large arm and motor velocities."""
    n = loop.n
    X = rng.standard_normal((count, n)) * 2.0
    X[:, loop.position] = -3.0 if loop.rests_in_contact() else 3.0
    X[:, loop.velocity] = 40.0 * np.sign(X[:, loop.velocity] + 1e-12) * (1 + np.abs(X[:, loop.velocity]))
    return X


def verify_polynomial(loop, V, data, vertices, k_range, c_range, samples: int, seed: int
                      ) -> RobustVerification:
    t0 = time.perf_counter()
    records = check_identities(V, data["program"], data["Q"], data["S"])
    rng = np.random.default_rng(seed)
    corners, notes = [], []
    shared = {k: r for k, r in records.items() if not k.startswith("corner")}
    traj_rise, traj_count, crossings = -math.inf, 0, 0
    checked = list(vertices)
    for j, (k, c) in enumerate(vertices):
        own = dict(shared, **{name: r for name, r in records.items() if name.startswith(f"corner {j + 1}")})
        ver = _sampled_verification(V, loop.normalized(k, c), own, samples, rng)
        corners.append(ver)
        if not ver.passed:
            notes.append(f"corner (k, c) = ({k:g}, {c:g}): {ver.notes[0]}")
    interior = []
    if k_range[1] > k_range[0]:
        for _ in range(INTERIOR_POINTS):
            k = float(rng.uniform(*k_range))
            ver = _sampled_verification(V, loop.normalized(k, c_range[0]), {}, max(1, samples // 2), rng)
            interior.append((k, c_range[0], ver))
            if not ver.passed:
                notes.append(f"inside the box at k = {k:.6g}: {ver.notes[0]}")
        checked.append((interior[0][0], c_range[0]))
    for k, c in checked:
        system = loop.normalized(k, c)
        rise, cross = trajectory_decrease(V, system, _starts(loop, system, rng, TRAJECTORIES))
        traj_rise, traj_count, crossings = max(traj_rise, rise), traj_count + TRAJECTORIES, crossings + cross
    if not traj_rise < 0:
        notes.append(f"V rises along a simulated trajectory (relative rise {traj_rise:.3g})")
    worst, count, where = _hurwitz_scan(loop, k_range, c_range)
    if not worst < 0:
        notes.append(f"the contact cell is not Hurwitz at (k, c) = ({where[0]:.6g}, {where[1]:.6g})")
    ok = (all(v.passed for v in corners) and all(v.passed for _, _, v in interior)
          and traj_rise < 0 and worst < 0)
    notes.append(f"{traj_count} simulated trajectories ({crossings} surface crossings): largest "
                 f"relative change of V between samples {traj_rise:.3g}")
    return RobustVerification(passed=bool(ok), corners=tuple(corners), interior=tuple(interior),
                              hurwitz_max_real=float(worst), hurwitz_grid=count, notes=tuple(notes),
                              seconds=time.perf_counter() - t0, trajectory_rise=float(traj_rise),
                              trajectories=traj_count)


def one_polynomial(loop, k_range, c_range, vertices, *, degree: int, solver: str, verify_samples: int,
                   seed: int, started: float) -> RobustCertificate:
    """Search and verify one piecewise polynomial V for the box (see the module's docstring)."""
    systems = [loop.normalized(k, c) for k, c in vertices]
    # no first-order fallback: at its accuracy the Gram matrices do not absorb the residuals of
    # these identities (their eigenvalues are ~1e-5), so SCS serves as a cross-check (solver='SCS')
    outcome, data = solve_sos(systems, degree, solver)
    attempts = [dict(data["report"], seconds=data["seconds"])]
    box = dict(k_range=k_range, damping_range=c_range, vertices=tuple(vertices), method="polynomial")
    report = dict(data["report"], attempts=attempts)
    corners = f"{len(vertices)} corner{'s' if len(vertices) != 1 else ''}"
    if outcome != "feasible":
        status = "not certified" if outcome == "infeasible" else "numerical trouble"
        failed = "; ".join(f"{a['name']}: {a['status']}" for a in attempts)
        why = (f"the degree-{degree} SOS program of the {corners} is infeasible; inconclusive, not a proof "
               "of instability" if outcome == "infeasible" else
               f"the SOS program of the {corners} was not solved ({failed}); inconclusive")
        return RobustCertificate(status=status, systems=tuple(systems), reason=why, notes=(why,),
                                 solve_seconds=time.perf_counter() - started, solver=report,
                                 scaling=data.get("D"), **box)
    V = data["V"]
    ver = verify_polynomial(loop, V, data, list(vertices), k_range, c_range, int(verify_samples), int(seed))
    status = "certified" if ver.passed else "numerical trouble"
    if ver.passed:
        why = (f"one piecewise polynomial Lyapunov function of degree {degree} was found by sum of squares "
               f"for the {corners} of the box and verified (SOS identities with their residuals, samples "
               "at the corners and inside, simulated trajectories)")
    else:
        why = "the SOS solution did not pass the verification: " + next(iter(ver.notes), "failed")
    margin = min((_margin(v) for v in ver.corners), default=math.nan)
    return RobustCertificate(status=status, systems=tuple(systems), scaling=data["D"], verification=ver,
                             reason=why, notes=tuple(ver.notes), solve_seconds=time.perf_counter() - started,
                             margin=float(margin), solver=report, polynomial=V, **box)
