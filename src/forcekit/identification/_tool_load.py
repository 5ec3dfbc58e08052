"""A wrist force/torque sensor's load: tool mass, centre of gravity and sensor bias from static poses.

At rest in free space a sensor of MuJoCo's convention (the arm side's wrench
on the tool side, sensor frame, see :mod:`forcekit.control`) reads the bias
minus the tool's gravity wrench.  With ``g_s = R^T g`` the gravity in the
sensor frame of a pose (``R``: base <- sensor)::

    f   = b_f - m g_s               = b_f + (-g_s) m
    tau = b_tau - (m c) x g_s       = b_tau + [g_s]x (m c)

linear in ``theta = (m, m c, b_f, b_tau)``, ten unknowns (Kubus, Kroger & Wahl
2008, the static rows of their model, without the accelerations).  Stacking
N poses gives ``y = A theta``, solved by least squares.  The force rows hold
only ``m`` and ``b_f``, the torque rows only ``m c`` and ``b_tau``, so the
two units never mix.  The problem has full rank exactly when the poses'
gravity directions in the sensor frame do not all lie on one line (three
poses whose ``g_s`` are not collinear points): one direction cannot tell the
weight from the force bias, two cannot fix the first moment along their
difference.  Turning the tool about the vertical alone changes nothing.

References
----------
D. Kubus, T. Kroger, F. M. Wahl, "On-line estimation of inertial parameters
using a recursive total least-squares approach", IEEE/RSJ IROS 2008.
S. Vougioukas, "Bias estimation and gravity compensation for force-torque
sensors", WSEAS 2001 (the static case, the bias with the load).
"""

from __future__ import annotations

import math

import numpy as np

from .._core.errors import ParameterError
from .._core.validate import _fail
from ..control import GRAVITY, WrenchProcessing
from ._base import Estimator

__all__ = ["ToolLoadEstimator"]

#: The names of the unknowns, in the order of ``covariance_``.
PARAM_NAMES = ("mass", "mcx", "mcy", "mcz", "Fx0", "Fy0", "Fz0", "Tx0", "Ty0", "Tz0")
_ORTHONORMAL_TOL = 1e-6


def _skew(a: np.ndarray) -> np.ndarray:
    """``[a]x`` with ``[a]x b = a x b``."""
    return np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])


def _poses(rotations, wrenches) -> tuple[np.ndarray, np.ndarray]:
    try:
        R = np.asarray(rotations, dtype=float)
        W = np.asarray(wrenches, dtype=float)
    except (TypeError, ValueError):
        raise ParameterError("ToolLoadEstimator.fit: expected rotations (N, 3, 3) and wrenches "
                             "(N, 6) of real numbers") from None
    if R.ndim != 3 or R.shape[1:] != (3, 3):
        raise _fail("ToolLoadEstimator.fit: rotations", f"<array of shape {R.shape}>",
                    "shape (N, 3, 3): one base <- sensor rotation per pose")
    if W.ndim != 2 or W.shape[1] != 6 or W.shape[0] != R.shape[0]:
        raise _fail("ToolLoadEstimator.fit: wrenches", f"<array of shape {W.shape}>",
                    f"shape ({R.shape[0]}, 6): one raw sensor wrench per pose")
    if not (np.all(np.isfinite(R)) and np.all(np.isfinite(W))):
        raise ParameterError("ToolLoadEstimator.fit: rotations and wrenches must be finite "
                             "(NaN or inf found)")
    error = np.abs(np.einsum("nji,njk->nik", R, R) - np.eye(3)).max(axis=(1, 2))
    bad = np.flatnonzero(error > _ORTHONORMAL_TOL)
    if bad.size:
        raise ParameterError(f"ToolLoadEstimator.fit: rotations[{bad[0]}] is not a rotation "
                             f"(|R^T R - I| = {error[bad[0]]:.3g}): expected orthonormal matrices")
    return R, W


class ToolLoadEstimator(Estimator):
    """Least-squares tool mass, centre of gravity and sensor bias from N static poses.

    An :class:`~forcekit.identification.Estimator`: ``fit(rotations,
    wrenches)`` with the sensor's orientations (base <- sensor) and its raw
    readings at rest, in free space; :meth:`processing` then builds the
    :class:`~forcekit.control.WrenchProcessing` that removes that load.
    :meth:`score` is the fit (%) of the model to readings,
    ``100 (1 - |y - y_hat| / |y - mean(y)|)`` over all channels.

    Parameters
    ----------
    fit_bias : bool
        Estimate the six sensor biases with the load (True), or take them as
        zero (a tared sensor: four unknowns, two poses suffice).
    tolerance : float
        A singular value of the column-equilibrated regressor below this
        fraction of the largest counts as zero (the rank test).

    Attributes
    ----------
    mass_ : float
        The tool's mass (kg).
    cog_ : ndarray (3,)
        Its centre of gravity in the sensor frame (m); zeros when ``mass_`` is 0.
    first_moment_ : ndarray (3,)
        ``mass_ * cog_`` (kg m), the estimated quantity.
    bias_ : ndarray (6,)
        The sensor's offset (N, N m).
    residual_rms_ : float
        RMS of all residuals (force and torque entries together);
        ``residual_rms_N_`` and ``residual_rms_Nm_`` of each part.
    covariance_ : ndarray (10, 10) or (4, 4)
        ``sigma^2 (A^T A)^-1`` per part, order :data:`PARAM_NAMES` (without the
        biases when they are not fitted); ``std_``: name -> standard deviation.
    rank_, n_poses_ : int

    Raises
    ------
    ParameterError
        From :meth:`fit`: shapes, non-finite values, a matrix that is not a
        rotation, or poses that do not determine the load (the message gives
        the rank and the poses needed).

    References
    ----------
    Kubus, Kroger & Wahl 2008; Vougioukas 2001.
    """

    _fitted_attribute = "mass_"

    def __init__(self, fit_bias: bool = True, tolerance: float = 1e-8) -> None:
        if not isinstance(fit_bias, bool):
            raise _fail("ToolLoadEstimator.fit_bias", fit_bias, "True or False")
        if (isinstance(tolerance, bool) or not isinstance(tolerance, int | float)
                or not 0.0 < tolerance < 1.0):
            raise _fail("ToolLoadEstimator.tolerance", tolerance, "a number in (0, 1)")
        self.fit_bias = fit_bias
        self.tolerance = tolerance

    @property
    def n_unknowns(self) -> int:
        return 10 if self.fit_bias else 4

    def regressor(self, rotations) -> np.ndarray:
        """The regressor ``A`` (6N, n_unknowns): rows f then tau of each pose, columns
        :data:`PARAM_NAMES` (the bias columns only with ``fit_bias``)."""
        R = np.asarray(rotations, dtype=float)
        g_s = np.einsum("nji,j->ni", R, np.asarray(GRAVITY))           # R^T g per pose
        rows = []
        for g in g_s:
            block = np.zeros((6, 10))
            block[:3, 0] = -g
            block[3:, 1:4] = _skew(g)
            block[:, 4:] = np.eye(6)
            rows.append(block if self.fit_bias else block[:, :4])
        return np.vstack(rows)

    def fit(self, rotations, wrenches) -> ToolLoadEstimator:
        """Learn the load from the sensor's ``rotations`` (N, 3, 3) and raw ``wrenches`` (N, 6).

        Returns
        -------
        self
        """
        self._discard_fit()
        R, W = _poses(rotations, wrenches)
        A, y = self.regressor(R), W.reshape(-1)
        n = self.n_unknowns
        scale = np.linalg.norm(A, axis=0)
        scale[scale == 0.0] = 1.0
        s = np.linalg.svd(A / scale, compute_uv=False)
        rank = int(np.sum(s > self.tolerance * s[0])) if s.size else 0
        if rank < n:
            need = ("at least 3 static poses whose gravity directions in the sensor frame do not "
                    "all lie on one line (turn the tool about two horizontal axes, or to three "
                    "tilts about one)") if self.fit_bias else \
                ("at least 2 static poses with different gravity directions in the sensor frame")
            directions = np.unique(np.round(np.einsum("nji,j->ni", R, np.asarray(GRAVITY)), 6),
                                   axis=0).shape[0]
            raise ParameterError(f"ToolLoadEstimator.fit: {R.shape[0]} pose(s) with {directions} "
                                 f"distinct gravity direction(s) give a regressor of rank {rank} of "
                                 f"{n}: the load is not determined; expected {need}")
        theta, *_ = np.linalg.lstsq(A, y, rcond=None)
        residual = y - A @ theta
        res = residual.reshape(-1, 6)
        sigma2_f = float(np.sum(res[:, :3] ** 2)) / max(3 * R.shape[0] - (4 if self.fit_bias else 1), 1)
        sigma2_t = float(np.sum(res[:, 3:] ** 2)) / max(3 * R.shape[0] - (6 if self.fit_bias else 3), 1)
        # the force and torque rows hold disjoint unknowns: each part's covariance with its own sigma
        weights = np.tile(np.r_[np.full(3, 1.0 / max(sigma2_f, 1e-300)),
                                np.full(3, 1.0 / max(sigma2_t, 1e-300))], R.shape[0])
        info = A.T @ (A * weights[:, None])
        covariance = np.linalg.inv(info) if sigma2_f > 0 and sigma2_t > 0 else np.zeros((n, n))
        m = float(theta[0])
        self.first_moment_ = theta[1:4].copy()
        self.cog_ = self.first_moment_ / m if m != 0.0 else np.zeros(3)
        self.bias_ = theta[4:10].copy() if self.fit_bias else np.zeros(6)
        self.covariance_ = covariance
        self.std_ = dict(zip(PARAM_NAMES, np.sqrt(np.diag(covariance)).tolist(), strict=False))
        self.residual_rms_ = math.sqrt(float(np.mean(residual ** 2)))
        self.residual_rms_N_ = math.sqrt(float(np.mean(res[:, :3] ** 2)))
        self.residual_rms_Nm_ = math.sqrt(float(np.mean(res[:, 3:] ** 2)))
        self.rank_, self.n_poses_ = rank, int(R.shape[0])
        self.mass_ = m                      # last: its presence means "fitted"
        return self

    def predict(self, rotations) -> np.ndarray:
        """The readings (N, 6) the fitted load gives at rest at these orientations."""
        self._check_fitted()
        theta = np.r_[self.mass_, self.first_moment_, self.bias_]
        return (self.regressor(rotations) @ theta[: self.n_unknowns]).reshape(-1, 6)

    def score(self, rotations, wrenches) -> float:
        """The fit (%) of the model's readings to ``wrenches`` at ``rotations`` (100: exact)."""
        R, W = _poses(rotations, wrenches)
        err = np.linalg.norm(W - self.predict(R))
        spread = np.linalg.norm(W - W.mean(axis=0))
        return 100.0 * (1.0 - err / spread) if spread > 0 else (100.0 if err == 0 else -math.inf)

    def processing(self, *, tool_offset_m=(0.0, 0.0, 0.0), lowpass_hz: float | None = None,
                   Ts: float = 0.002) -> WrenchProcessing:
        """The :class:`~forcekit.control.WrenchProcessing` removing the identified bias and load.

        Parameters
        ----------
        tool_offset_m : array_like (3,)
            From the sensor origin to the tool site, sensor frame (m).
        lowpass_hz, Ts : float
            As for :class:`~forcekit.control.WrenchProcessing`.

        Raises
        ------
        ParameterError
            An identified mass below zero (a sensor reading the opposite sign
            of the convention, or readings taken in contact).
        """
        self._check_fitted()
        if self.mass_ < 0.0:
            raise ParameterError(f"ToolLoadEstimator.mass_ = {self.mass_:.6g} kg: expected a mass "
                                 ">= 0 (does the sensor read the arm side's wrench on the tool, "
                                 "and were the poses free of contact?)")
        return WrenchProcessing(tool_mass_kg=self.mass_, tool_cog_m=tuple(self.cog_),
                                bias=tuple(self.bias_), tool_offset_m=tool_offset_m,
                                lowpass_hz=lowpass_hz, Ts=Ts)
