"""Stationary point of impedance control against a spring surface."""

from __future__ import annotations

import numpy as np

__all__ = ["impedance_equilibrium"]


def impedance_equilibrium(K, k, xr, xc):
    """Stationary position and force of impedance control, eqs. (5.5)-(5.6).

    ``x_inf = (K xr + k xc) / (K + k)`` and ``F_inf = K (xr - x_inf)`` when the
    reference lies beyond the surface (``xr > xc``); otherwise the robot stops
    at ``xr`` without contact (``F_inf = 0``).  Vectorised over its arguments,
    so a time-varying surface position gives the quasi-static prediction.

    Parameters
    ----------
    K : float or array
        Impedance stiffness (N/rad).
    k : float or array
        Surface stiffness (N/rad).
    xr, xc : float or array
        Reference and surface positions (rad).

    Returns
    -------
    x_inf, F_inf : float or ndarray
        Position (rad) and contact force (N).

    References
    ----------
    Henriksson 2000, eqs. (5.5)-(5.6); for K = 5, k = 5, xr = 10, xc = 7:
    x_inf = 8.5 rad, F_inf = 7.5 N.
    """
    K, k, xr, xc = (np.asarray(a, dtype=float) for a in (K, k, xr, xc))
    contact = xr > xc
    x_inf = np.where(contact, (K * xr + k * xc) / (K + k), xr)
    F_inf = np.where(contact, K * (xr - x_inf), 0.0)
    if x_inf.ndim == 0:
        return float(x_inf), float(F_inf)
    return x_inf, F_inf
