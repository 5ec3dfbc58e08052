"""The circle studies' set-up: the arm and its board, the reference, the laws and their gains.

Kept apart from :mod:`._circle_study` (the checks and the report) so the choices
that make a run -- geometry, gains, the start pose -- sit in one place.

The reference circle lies in the arm's vertical plane (the plane joints 2 and 3
draw in, as in the thesis), through the board's drawing centre; the board is
tilted about its horizontal axis, so the reference's depth beyond the board
changes by +- r sin(tilt) along the circle.

References
----------
Henriksson 2000, Figs 5.6-5.8, eqs. (5.3)-(5.6); Raibert and Craig 1981 (hybrid);
Chiaverini and Sciavicco 1993 (parallel).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .._core.errors import ParameterError

__all__ = ["build_setup", "inverse_kinematics", "circle_axes", "board_axes", "GAINS"]

#: the laws' gains (task space, base frame): what each study's run uses
GAINS: dict[str, dict[str, Any]] = {
    # stiff in the arm's drawing plane (x, z), soft along the board's normal (y): joint 1 is the
    # impedance-controlled one in the thesis; force feedback (5.3)-(5.4) with integral action
    "impedance": {"K_N_per_m": (3000.0, 500.0, 3000.0), "D_Ns_per_m": (120.0, 30.0, 120.0),
                  "force_gain": 1.0, "Ti_s": 0.1},
    "direct": {"force_gain": 1.0, "Ti_s": 0.05, "K_N_per_m": (3000.0, 500.0, 3000.0),
               "D_Ns_per_m": (120.0, 30.0, 120.0)},
    "hybrid": {"Kp_N_per_m": 3000.0, "Kd_Ns_per_m": 120.0, "force_gain": 1.0, "Ti_s": 0.05},
    "parallel": {"K_N_per_m": 3000.0, "D_Ns_per_m": 120.0, "force_gain": 1.0, "Ti_s": 0.05},
}


def _unit(v: Any) -> np.ndarray:
    v = np.asarray(v, dtype=float)
    return v / np.linalg.norm(v)


def circle_axes(push_direction: Any) -> tuple[np.ndarray, np.ndarray]:
    """(u, v): the arm's vertical plane facing the board: u horizontal, v = z (up)."""
    d = np.asarray(push_direction, dtype=float)
    z = np.array([0.0, 0.0, 1.0])
    d_h = d - (d @ z) * z
    if np.linalg.norm(d_h) < 1e-9:
        raise ParameterError(f"push_direction = {d.tolist()}: expected a board facing the arm sideways, "
                             "not a horizontal one")
    return _unit(np.cross(_unit(d_h), z)), z


def board_axes(board: Any) -> tuple[np.ndarray, np.ndarray]:
    """(e1, e2): the board's plane, e1 horizontal (its tilt axis), e2 up the board."""
    d = np.asarray(board.push_direction, dtype=float)
    z = np.array([0.0, 0.0, 1.0])
    e2 = _unit(z - (z @ d) * d)
    return _unit(np.cross(d, e2)) * 1.0, e2


def inverse_kinematics(kinematics: Any, target_m: Any, q_start: Any, *, iterations: int = 200,
                       tolerance_m: float = 1e-9) -> np.ndarray:
    """Joint angles that put the tool site at ``target_m``: damped Newton steps from ``q_start``.

    Raises
    ------
    ParameterError
        If the target is not reached (out of reach, or a singular path to it).
    """
    from ..multibody import damped_pinv

    target = np.asarray(target_m, dtype=float)
    q = np.array(q_start, dtype=float)
    err = np.inf
    for _ in range(iterations):
        kinematics.update(q)
        e = target - np.asarray(kinematics.position)
        err = float(np.linalg.norm(e))
        if err < tolerance_m:
            return q
        J = np.asarray(kinematics.jacobian)[:3]
        q = q + damped_pinv(J) @ e
    raise ParameterError(f"target {target.tolist()} m: the tool site ends {err:.3g} m from it after "
                         f"{iterations} steps: expected a point within the arm's reach")


def build_setup(law: str, tilt_deg: int, *, force_reference_N: float | None = None) -> dict[str, Any]:
    """Everything a circle run needs (see :class:`forcekit.studies._circle_study.CircleStudy`)."""
    from .. import multibody as mb
    from . import _circle_study as cs
    from ._circle_metrics import normal_stiffness

    F_ref = cs.FORCE_REFERENCE_N if force_reference_N is None else float(force_reference_N)
    board = mb.Whiteboard(tilt_deg=float(tilt_deg))
    arm = mb.irb2000_arm(board=board)
    d = np.asarray(board.push_direction, dtype=float)
    u, v = circle_axes(d)
    surface = np.asarray(board.surface_point, dtype=float)
    gains = dict(GAINS[law])
    if law == "impedance":
        K = gains["K_N_per_m"]
        Kn = normal_stiffness(K, d)
        k = float(board.stiffness_N_per_m)
        depth = F_ref * (Kn + k) / (Kn * k)          # eq. (5.6) along the normal: F_nom = F_ref
    else:
        depth = 0.0
    centre = surface + depth * d
    start_point = centre + cs.RADIUS_M * u
    # the pen's first point on the resting surface, and the stand-off it approaches from
    first_surface = start_point - board.depth(start_point) * d
    standoff = first_surface - cs.STANDOFF_M * d
    approach = mb.Approach(standoff, start_point, cs.APPROACH_S)
    circle = mb.Circle(centre, cs.RADIUS_M, u, v, cs.PERIOD_S, start_s=cs.CIRCLE_START_S, ramp_s=cs.RAMP_S)
    trajectory = mb.Sequence((approach, circle), (cs.CIRCLE_START_S,))
    kin = arm.kinematics()
    q0 = inverse_kinematics(kin, standoff, arm.home)

    if law == "impedance":
        controller = mb.CartesianImpedance(arm, trajectory=trajectory, **gains)
        what = (f"K = diag{tuple(gains['K_N_per_m'])} N/m (K_n = {Kn:.1f} N/m along the tilted normal), "
                f"D = diag{tuple(gains['D_Ns_per_m'])} N s/m, Kc = {gains['force_gain']:g}, "
                f"Ti = {gains['Ti_s']:g} s; the reference {1e3 * depth:.3f} mm beyond the board's "
                f"resting surface at the centre (nominal force {F_ref:g} N)")
    else:
        cls = {"direct": mb.DirectForce, "hybrid": mb.HybridForcePosition,
               "parallel": mb.ParallelForcePosition}[law]
        controller = cls(arm, push_direction=d, force_reference_N=F_ref, trajectory=trajectory, **gains)
        what = ", ".join(f"{k} = {val}" for k, val in gains.items()) + f"; F_ref = {F_ref:g} N along the normal"
    description = (f"{what}; observers on (the laws' default); a {2e3 * cs.RADIUS_M:g} mm circle in "
                   f"{cs.PERIOD_S:g} s in the arm's vertical plane after a {1e3 * cs.STANDOFF_M:g} mm approach")
    params = {"type": law, "tilt_deg": float(tilt_deg), "force_reference_N": F_ref,
              "radius_m": cs.RADIUS_M, "period_s": cs.PERIOD_S, "reference_depth_m": depth,
              **{k: (list(val) if isinstance(val, tuple) else val) for k, val in gains.items()}}
    e1, e2 = board_axes(board)
    return {"arm": arm, "board": board, "trajectory": trajectory, "law": controller, "q0": q0,
            "K_N_per_m": gains.get("K_N_per_m"), "params": params, "description": description,
            "board_axes": (e1, e2, surface), "render": _renderer(arm)}


def _renderer(arm: Any):
    """``render(result) -> (png bytes or None, note)``: the arm at the board mid-drawing, if it can."""

    def render(result: Any) -> tuple[bytes | None, str]:
        try:
            from ..multibody import render_png
        except ImportError:
            return None, "no renderer in this build (forcekit.multibody.render_png)"
        q = np.asarray(result.q)[len(result.q) // 2]
        try:
            return render_png(arm, q), ""
        except Exception as exc:  # noqa: BLE001 - offscreen rendering is optional: say why it is absent
            return None, f"offscreen rendering unavailable here: {type(exc).__name__}: {exc}"

    return render
