"""Damped least squares: a pseudo-inverse that stays bounded near singularities.

References
----------
C. W. Wampler, "Manipulator inverse kinematic solutions based on vector
formulations and damped least-squares methods", IEEE Trans. SMC 16(1), 1986;
Y. Nakamura, H. Hanafusa, "Inverse kinematic solutions with singularity
robustness for robot manipulator control", J. Dyn. Sys. Meas. Control 108, 1986
(the damping switched on only near a singularity).
"""

from __future__ import annotations

import numpy as np

from .._core import validate as v
from .._core.errors import ParameterError

__all__ = ["damped_pinv"]


def damped_pinv(J, *, damping: float = 0.05, threshold: float | None = None) -> np.ndarray:
    """Damped least-squares pseudo-inverse of ``J`` (m, n): ``J^T (J J^T + lambda^2 I)^-1``.

    The damping ``lambda^2 = damping^2 (1 - (s_min / threshold)^2)`` acts only when the
    smallest singular value ``s_min`` falls below ``threshold`` (Nakamura and
    Hanafusa 1986), so away from singularities it is the exact pseudo-inverse.

    Parameters
    ----------
    J : array_like (m, n)
        Finite.
    damping : float
        The largest damping ``lambda`` (same units as ``J``'s singular values).
    threshold : float, optional
        Singular value below which damping starts; default ``2 * damping``.

    Returns
    -------
    ndarray (n, m)
        Finite for every finite ``J`` (a zero matrix for ``J = 0``).

    References
    ----------
    Wampler 1986; Nakamura and Hanafusa 1986.
    """
    J = np.asarray(J, dtype=float)
    if J.ndim != 2 or not np.all(np.isfinite(J)):
        raise ParameterError(f"J of shape {J.shape}: expected a finite matrix (m, n)")
    damping = v.nonnegative("damping", damping)
    threshold = 2.0 * damping if threshold is None else v.nonnegative("threshold", threshold)
    U, s, Vt = np.linalg.svd(J, full_matrices=False)
    smin = s[-1] if s.size else 0.0
    lam2 = damping ** 2 * (1.0 - (smin / threshold) ** 2) if smin < threshold else 0.0
    denom = s * s + lam2
    inv = np.divide(s, denom, out=np.zeros_like(s), where=denom > 0)
    return (Vt.T * inv) @ U.T
