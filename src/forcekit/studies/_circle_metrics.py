"""The circle on the tilted whiteboard, measured: force and tracking errors, the impedance's prediction.

Everything here reads recorded arrays (a multibody task result: the tool positions,
the normal force, the true and the estimated joint velocities) and the geometry (the
board's ``push_direction`` d, unit, into the board, and its ``depth(p)``), so it
works on synthetic data as well as on a run.

The drawing window
------------------
Every metric is taken over the DRAWING: from the end of the circle's ramp-in (the
approach, the first contact and the smooth start of the circle are over; time
``window_start_s``) to the end of the run, which the circle studies make exactly one
period later.  Outside it the pen is still approaching or the circle still
accelerating: neither is what the thesis' Fig 5.6 compares.

The impedance's prediction
--------------------------
Cartesian impedance f = K (x_r - x) (- D xdot) with force feedback of any gain
Kc (and integral action) holds the measured exerted force at f_imp at
equilibrium, f_meas = f_imp, whatever Kc ((5.3)-(5.6)).  The board is a spring
of stiffness k along its normal d; the pen tip rides on its surface, so the
exerted force is F_n d (a frictionless board) with F_n = k s, s = depth(x) the
board's displacement.  Quasi-statically (the circle slow against the contact's
normal mode, damping forces negligible):

    F_n d = K (x_r - x)  =>  x_r - x = F_n K^-1 d
    d . (x_r - x) = depth(x_r) - depth(x) = delta_r - F_n / k
    =>  F_n = delta_r / (d^T K^-1 d + 1/k) = K_n k / (K_n + k) * delta_r,

with K_n = 1 / (d^T K^-1 d) the impedance's stiffness along the TILTED normal
(for an isotropic K = kappa I, K_n = kappa; for a diagonal K in the base frame and
a tilted board, the compliance along d, not K's diagonal entry) and
delta_r(t) = depth(x_r(t)) the depth of the reference point beyond the board's
resting surface: eq. (5.6), F_inf = K k (x_r - x_c)/(K + k), along the normal
with x_c changing as the circle climbs the tilted board.  Out of contact
(delta_r <= 0) the prediction is 0.

``impedance_force_prediction_error`` is the largest deviation of the measured
normal force from that prediction over the drawing, relative to the predicted
force's mean: max_t |F_n(t) - F_pred(t)| / mean_t F_pred(t) (a fraction; the
done-when asks <= 10 %).  Relative to the mean, not pointwise, so that it stays
meaningful where the prediction is small; the largest, not the RMS, so that no
part of the circle escapes it (the RMS is reported beside it).

References
----------
Henriksson 2000, eqs. (5.5)-(5.6), Figs 5.6-5.8 (the tilted screen), ch. 8.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from .._core.errors import ParameterError

__all__ = ["drawing_mask", "rms", "normal_force_rms_error", "tangential_errors",
           "tangential_rms_error", "velocity_rms_error", "normal_stiffness",
           "impedance_force_prediction", "prediction_error", "spread", "circle_metrics"]


def drawing_mask(t: Any, window_start_s: float) -> np.ndarray:
    """The samples of the drawing: ``t >= window_start_s`` (boolean, same length as ``t``).

    Raises
    ------
    ParameterError
        If no sample lies in the window.
    """
    t = np.asarray(t, dtype=float)
    mask = t >= window_start_s - 1e-12
    if not mask.any():
        raise ParameterError(f"window_start_s = {window_start_s!r}: expected a time within the "
                             f"record (0 to {float(t[-1]) if t.size else 0.0:g} s)")
    return mask


def rms(x: Any) -> float:
    """Root mean square of the entries of ``x`` (over all axes)."""
    x = np.asarray(x, dtype=float)
    return float(np.sqrt(np.mean(x * x)))


def _unit(name: str, d: Any) -> np.ndarray:
    d = np.asarray(d, dtype=float).reshape(-1)
    n = float(np.linalg.norm(d))
    if d.shape != (3,) or not np.isfinite(n) or n == 0.0:
        raise ParameterError(f"{name} = {d!r}: expected a nonzero 3-vector")
    return d / n


def normal_force_rms_error(normal_force_N: Any, reference_N: float, mask: Any) -> float:
    """RMS of F_n - F_ref over the samples of ``mask`` (N)."""
    f = np.asarray(normal_force_N, dtype=float)[np.asarray(mask, dtype=bool)]
    return rms(f - float(reference_N))


def tangential_errors(tool_position_m: Any, reference_position_m: Any, push_direction: Any) -> np.ndarray:
    """Per sample, the distance in the board's plane between the drawn and the reference point (m).

    ``|(I - d d^T)(p - r)|``: the part of the tracking error along the board; the
    part along the normal d is the force loop's (or the impedance's) business.
    """
    d = _unit("push_direction", push_direction)
    e = np.asarray(tool_position_m, dtype=float) - np.asarray(reference_position_m, dtype=float)
    e_plane = e - np.outer(e @ d, d)
    return np.linalg.norm(e_plane, axis=1)


def tangential_rms_error(tool_position_m: Any, reference_position_m: Any, push_direction: Any,
                         mask: Any) -> float:
    """RMS over ``mask`` of :func:`tangential_errors` (m)."""
    return rms(tangential_errors(tool_position_m, reference_position_m, push_direction)[np.asarray(mask, bool)])


def velocity_rms_error(estimate_rad_s: Any, true_rad_s: Any, mask: Any) -> float:
    """RMS over ``mask`` of the joint-velocity estimate's error, as a vector: sqrt(mean_t |w_hat - w|^2)."""
    e = np.asarray(estimate_rad_s, dtype=float) - np.asarray(true_rad_s, dtype=float)
    e = e.reshape(e.shape[0], -1)[np.asarray(mask, bool)]
    return float(np.sqrt(np.mean(np.sum(e * e, axis=1))))


def normal_stiffness(K_N_per_m: Any, push_direction: Any) -> float:
    """The impedance's stiffness along the normal d: K_n = 1 / (d^T K^-1 d) (N/m).

    ``K_N_per_m``: a scalar (isotropic), 3 diagonal values or a 3x3 matrix (base
    frame), symmetric positive definite.
    """
    d = _unit("push_direction", push_direction)
    K = np.asarray(K_N_per_m, dtype=float)
    if K.ndim == 0:
        K = float(K) * np.eye(3)
    elif K.shape == (3,):
        K = np.diag(K)
    if K.shape != (3, 3) or not np.all(np.isfinite(K)):
        raise ParameterError(f"K_N_per_m = {K_N_per_m!r}: expected a number, 3 values or a 3x3 matrix")
    sym = 0.5 * (K + K.T)
    if not np.allclose(K, K.T, atol=1e-9 * max(1.0, float(np.abs(K).max()))) or np.linalg.eigvalsh(sym).min() <= 0:
        raise ParameterError(f"K_N_per_m = {K_N_per_m!r}: expected a symmetric positive definite "
                             "stiffness (the prediction needs its compliance K^-1)")
    return float(1.0 / (d @ np.linalg.solve(sym, d)))


def impedance_force_prediction(K_N_per_m: Any, board_stiffness_N_per_m: float, push_direction: Any,
                               reference_depth_m: Any) -> np.ndarray:
    """The quasi-static normal force of impedance control against the board on its spring (N).

    F_pred = K_n k / (K_n + k) * max(depth(x_r), 0) with K_n = :func:`normal_stiffness`
    (see the module's derivation: eq. (5.6) along the tilted normal).
    """
    k = float(board_stiffness_N_per_m)
    if not k > 0 or not np.isfinite(k):
        raise ParameterError(f"board_stiffness_N_per_m = {board_stiffness_N_per_m!r}: expected a "
                             "positive finite stiffness")
    Kn = normal_stiffness(K_N_per_m, push_direction)
    depth = np.asarray(reference_depth_m, dtype=float)
    return Kn * k / (Kn + k) * np.maximum(depth, 0.0)


def prediction_error(force_N: Any, predicted_N: Any, mask: Any) -> tuple[float, float]:
    """(max, RMS) over ``mask`` of |F - F_pred| relative to the mean of F_pred (fractions)."""
    m = np.asarray(mask, bool)
    f, p = np.asarray(force_N, dtype=float)[m], np.asarray(predicted_N, dtype=float)[m]
    scale = float(np.mean(p))
    if not scale > 0:
        raise ParameterError(f"predicted force mean = {scale!r} N over the drawing: expected contact "
                             "(a reference beyond the board's surface)")
    dev = np.abs(f - p)
    return float(dev.max() / scale), rms(dev) / scale


def spread(x: Any, mask: Any) -> float:
    """max - min over ``mask``."""
    x = np.asarray(x, dtype=float)[np.asarray(mask, bool)]
    return float(x.max() - x.min())


def circle_metrics(*, t: Any, tool_position_m: Any, normal_force_N: Any, reference: Callable[[float], Any],
                   push_direction: Any, depth: Callable[[Any], float], force_reference_N: float,
                   window_start_s: float, velocity_estimate_rad_s: Any = None, true_velocity_rad_s: Any = None,
                   impedance_K_N_per_m: Any = None, board_stiffness_N_per_m: float | None = None,
                   ) -> tuple[dict[str, float], dict[str, np.ndarray]]:
    """The circle run's metrics, and the per-sample series the figures draw.

    Parameters
    ----------
    t, tool_position_m, normal_force_N : array_like
        Sample times (N,), tool positions (N, 3) in the base frame, normal force (N,).
    reference : callable
        t -> the reference point (3,) (the trajectory's ``position``).
    push_direction : array_like
        d, unit, into the board.
    depth : callable
        p (3,) -> the depth of p beyond the board's resting surface along d (m).
    force_reference_N : float
        The normal-force reference (for impedance control: the nominal force its
        reference depth was chosen for).
    window_start_s : float
        Start of the drawing window (see the module's docstring).
    velocity_estimate_rad_s, true_velocity_rad_s : array_like, optional
        (N, n): the law's joint-velocity estimate and the true one.
    impedance_K_N_per_m, board_stiffness_N_per_m : optional
        Given both: the impedance prediction and its error are computed.

    Returns
    -------
    metrics : dict
        ``normal_force_reference_N``, ``normal_force_rms_error_N``,
        ``normal_force_rms_error_fraction`` (of the reference), ``normal_force_mean_N``,
        ``normal_force_spread_N`` (max - min), ``tangential_rms_error_m``,
        ``tangential_max_error_m``, ``window_start_s``, ``window_end_s``; with
        velocities ``velocity_rms_error_rad_s`` and ``velocity_rms_rad_s`` (the true
        velocity's); with the impedance ``normal_force_predicted_mean_N``,
        ``normal_force_predicted_spread_N``, ``impedance_force_prediction_error``
        (max, fraction), ``impedance_force_prediction_rms_error`` (fraction) and
        ``impedance_normal_stiffness_N_per_m`` (K_n).
    series : dict
        ``t``, ``normal_force``, ``reference_position``, ``tangential_error``,
        ``reference_depth``, ``mask`` and, with the impedance, ``predicted_force``.
    """
    t = np.asarray(t, dtype=float)
    p = np.asarray(tool_position_m, dtype=float)
    f = np.asarray(normal_force_N, dtype=float)
    if p.shape != (t.size, 3) or f.shape != (t.size,):
        raise ParameterError(f"tool_position_m {p.shape} and normal_force_N {f.shape}: expected "
                             f"({t.size}, 3) and ({t.size},), one row per sample time")
    mask = drawing_mask(t, window_start_s)
    r = np.array([np.asarray(reference(float(ti)), dtype=float) for ti in t])
    d = _unit("push_direction", push_direction)
    e_t = tangential_errors(p, r, d)
    depth_r = np.array([float(depth(ri)) for ri in r])
    F_ref = float(force_reference_N)
    metrics: dict[str, float] = {
        "normal_force_reference_N": F_ref,
        "normal_force_rms_error_N": normal_force_rms_error(f, F_ref, mask),
        "normal_force_mean_N": float(np.mean(f[mask])),
        "normal_force_spread_N": spread(f, mask),
        "tangential_rms_error_m": rms(e_t[mask]),
        "tangential_max_error_m": float(e_t[mask].max()),
        "window_start_s": float(window_start_s),
        "window_end_s": float(t[-1]),
    }
    metrics["normal_force_rms_error_fraction"] = (metrics["normal_force_rms_error_N"] / abs(F_ref)
                                                  if F_ref else float("nan"))
    series: dict[str, np.ndarray] = {"t": t, "normal_force": f, "reference_position": r,
                                     "tangential_error": e_t, "reference_depth": depth_r, "mask": mask}
    if velocity_estimate_rad_s is not None and true_velocity_rad_s is not None:
        w = np.asarray(true_velocity_rad_s, dtype=float)
        metrics["velocity_rms_error_rad_s"] = velocity_rms_error(velocity_estimate_rad_s, w, mask)
        metrics["velocity_rms_rad_s"] = velocity_rms_error(np.zeros_like(w), w, mask)
    if impedance_K_N_per_m is not None and board_stiffness_N_per_m is not None:
        pred = impedance_force_prediction(impedance_K_N_per_m, board_stiffness_N_per_m, d, depth_r)
        worst, typical = prediction_error(f, pred, mask)
        metrics.update({
            "impedance_normal_stiffness_N_per_m": normal_stiffness(impedance_K_N_per_m, d),
            "normal_force_predicted_mean_N": float(np.mean(pred[mask])),
            "normal_force_predicted_spread_N": spread(pred, mask),
            "impedance_force_prediction_error": worst,
            "impedance_force_prediction_rms_error": typical,
        })
        series["predicted_force"] = pred
    return metrics, series
