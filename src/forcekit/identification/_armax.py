"""ARMAX models by the prediction-error method (Levenberg-Marquardt on the one-step errors).

Structure and orders as MATLAB's ``armax(data, [na nb nc nk])``::

    A(q) y(t) = B(q) u(t - nk) + C(q) e(t)

(see :mod:`forcekit.identification._arx` for the polynomial conventions).  The
criterion is ``V(theta) = sum_t e(t, theta)^2`` over ``t = t0 .. N-1`` with the
prediction errors

    e(t, theta) = (A(q) y(t) - B(q) u(t - nk)) / C(q)

(the filter 1/C started from rest at t0).  Their gradient is obtained by
filtering, all samples at once with :func:`scipy.signal.lfilter`:

    d e / d a_k =  y(t-k) / C,   d e / d b_k = -u(t-nk-k+1) / C,   d e / d c_k = -e(t-k) / C

i.e. ``psi = -de/dtheta`` is the regressor ``[-y, u, e]`` filtered by ``1/C``.
Each iteration takes a Levenberg-Marquardt step on the column-scaled Jacobian;
after a step the roots of C outside the unit circle are reflected inside
(``r -> 1/conj(r)``, which leaves the noise spectrum's shape unchanged) so the
predictor stays stable.  The start is the better (lower V) of the ARX estimate
with C = 1 and a Hannan-Rissanen estimate (a high-order ARX gives an estimate
of e, then A, B, C by linear least squares on [-y, u, e_hat]).

References
----------
L. Ljung, *System Identification: Theory for the User*, 2nd ed., 1999:
sec. 4.2 (ARMAX predictor), secs. 10.2-10.3 (Gauss-Newton and Levenberg-Marquardt
minimisation, the ARMAX gradient by filtering), sec. 9.3 (covariance
lambda (psi^T psi)^-1).
E. J. Hannan and J. Rissanen, "Recursive estimation of mixed autoregressive-moving
average order", *Biometrika* 69 (1982) 81-94 (the start).
K. Levenberg (1944), D. W. Marquardt (1963) (the damped step).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from scipy import signal

from .._core.errors import ParameterError
from ._arx import (PolynomialModel, _lags, _order, _regressors, _siso, check_samples,
                   least_squares_arx)

__all__ = ["ARMAX", "stabilize_polynomial"]


def stabilize_polynomial(c: np.ndarray, *, max_radius: float = 0.9999) -> np.ndarray:
    """Monic polynomial in q^-1 with the roots outside the unit circle reflected inside.

    Roots r with |r| > 1 become 1/conj(r); roots left on or too near the unit circle
    are pulled to ``max_radius``.
    """
    c = np.asarray(c, dtype=float)
    if len(c) <= 1:
        return c.copy()
    roots = np.roots(c)
    mags = np.abs(roots)
    if np.all(mags < max_radius):
        return c.copy()
    outside = mags > 1
    roots[outside] = 1 / np.conj(roots[outside])
    mags = np.abs(roots)
    near = mags > max_radius
    roots[near] *= max_radius / mags[near]
    return np.real(np.poly(roots))


def _solve_normal(Phi: np.ndarray, target: np.ndarray) -> np.ndarray:
    """Minimum-norm least squares through the column-scaled normal equations (starting values)."""
    w, W, scale, g = _scaled_normal_equations(Phi, target)
    keep = w > w[-1] * 1e-13
    return (W[:, keep] @ ((W[:, keep].T @ g) / w[keep])) / scale


def _scaled_normal_equations(J: np.ndarray, e: np.ndarray):
    """Eigen-decomposition (ascending w, W) of the column-scaled J^T J, the scale, and J^T e scaled.

    Normal equations cost one small matrix product per iteration (no LAPACK call
    on the tall J); the fixed point of the iteration is still the exact
    stationary point, since the gradient J^T e is formed directly.
    """
    scale = np.linalg.norm(J, axis=0)
    scale[scale == 0] = 1.0
    Js = J / scale
    w, W = np.linalg.eigh(Js.T @ Js)
    w = np.clip(w, 0.0, None)
    return w, W, scale, Js.T @ e


class ARMAX(PolynomialModel):
    """ARMAX model ``A(q) y(t) = B(q) u(t - nk) + C(q) e(t)`` by the prediction-error method.

    Orders as MATLAB's ``armax(data, [na nb nc nk])``: ``A`` has ``na``
    coefficients after its leading 1, ``B`` has ``nb`` coefficients starting at
    delay ``nk`` (``B_`` carries ``nk`` leading zeros), ``C`` has ``nc`` after its
    leading 1.

    Parameters
    ----------
    na : int >= 0
    nb : int >= 1
    nc : int >= 0
        ``nc = 0`` gives the ARX least-squares estimate.
    nk : int >= 0
        Input delay in samples.
    max_iter : int >= 0
        Largest number of Levenberg-Marquardt iterations.
    tol : float > 0
        Convergence when the relative decrease of V a full Gauss-Newton step
        predicts, ``(V - V_gn) / V``, is below ``tol``; or when three successive
        steps each lower V by less than ``tol * V`` (as when the optimum has C on
        the stability boundary, where the projected steps stall).

    Attributes
    ----------
    params_ : ndarray
        ``[a1..a_na, b1..b_nb, c1..c_nc]``.
    std_, covariance_ : ndarray
        ``noise_variance_ (psi^T psi)^-1`` at the optimum and its diagonal's root
        (Ljung 1999, sec. 9.3).
    noise_variance_ : float
        ``V / (N - t0 - d)``.
    loss_ : float
        ``V / (N - t0)`` (MATLAB's loss function).
    A_, B_, C_ : ndarray
        Polynomials in q^-1; C_ has all roots strictly inside the unit circle.
    Ts_ : float
    n_iter_ : int
        Accepted Levenberg-Marquardt steps.
    converged_ : bool
        Whether the tolerance was met before ``max_iter``.
    initial_params_ : ndarray
        The start (ARX or Hannan-Rissanen).

    References
    ----------
    Ljung 1999, secs. 10.2-10.3 (Gauss-Newton for ARMAX); Hannan & Rissanen 1982 (start).
    Henriksson 2000, Appendix B.1 (``armax(zi, [4 2 2 1])`` on the joint's PRBS data).

    Examples
    --------
    >>> model = ARMAX(na=4, nb=2, nc=2, nk=1).fit(estimation)       # doctest: +SKIP
    >>> model.fit_percent(validation, "simulation")                  # doctest: +SKIP
    """

    structure = "armax"

    def __init__(self, na: int, nb: int, nc: int, nk: int = 1, *, max_iter: int = 200,
                 tol: float = 1e-8) -> None:
        self.na = _order("ARMAX", "na", na, 0)
        self.nb = _order("ARMAX", "nb", nb, 1)
        self.nc = _order("ARMAX", "nc", nc, 0)
        self.nk = _order("ARMAX", "nk", nk, 0)
        self.max_iter = _order("ARMAX", "max_iter", max_iter, 0)
        if isinstance(tol, bool) or not isinstance(tol, (int, float)) or not (0 < tol < 1):
            raise ParameterError(f"ARMAX.tol = {tol!r}: expected a number in (0, 1)")
        self.tol = tol

    # -- the criterion
    def _errors(self, theta: np.ndarray, y0: np.ndarray, Phi: np.ndarray) -> np.ndarray:
        d_ab = self.na + self.nb
        c = np.concatenate([[1.0], theta[d_ab:]])
        return signal.lfilter([1.0], c, y0 - Phi @ theta[:d_ab])

    def _jacobian(self, theta: np.ndarray, e: np.ndarray, Phi: np.ndarray) -> np.ndarray:
        """d e / d theta = -psi, psi = [-y, u, e] lags filtered by 1/C (no loop over samples)."""
        d_ab = self.na + self.nb
        c = np.concatenate([[1.0], theta[d_ab:]])
        J_ab = -signal.lfilter([1.0], c, Phi, axis=0)
        if self.nc == 0:
            return J_ab
        ef = signal.lfilter([1.0], c, e)
        J_c = np.zeros((len(e), self.nc))
        for k in range(1, self.nc + 1):            # nc shifted copies, not a loop over samples
            J_c[k:, k - 1] = -ef[:-k]
        return np.hstack([J_ab, J_c])

    def _start(self, y: np.ndarray, u: np.ndarray, y0: np.ndarray, Phi: np.ndarray):
        na, nb, nc, nk = self.orders
        theta_arx, _, _, _ = least_squares_arx(y, u, na, nb, nk, owner="ARMAX.fit")
        start = np.concatenate([theta_arx, np.zeros(nc)])
        if nc == 0:
            return start
        candidates = [start]
        hr = self._hannan_rissanen(y, u)
        if hr is not None:
            candidates.append(hr)
        costs = [float(np.sum(self._errors(th, y0, Phi) ** 2)) for th in candidates]
        costs = [c if math.isfinite(c) else math.inf for c in costs]
        return candidates[int(np.argmin(costs))]

    def _hannan_rissanen(self, y: np.ndarray, u: np.ndarray) -> np.ndarray | None:
        na, nb, nc, nk = self.orders
        N = len(y)
        nh = max(10, 2 * (na + nc), nb)
        while nh > max(na, nb, nc) and 2 * nh + nk >= (N - nh - nk) / 5:
            nh //= 2
        if nh <= max(na, nc):
            return None
        th0 = max(nh, nk + nh - 1)
        Phi_h = _regressors(y, u, nh, nh, nk, th0)
        theta_h = _solve_normal(Phi_h, y[th0:])
        e_hat = np.zeros(N)
        e_hat[th0:] = y[th0:] - Phi_h @ theta_h
        if not np.sum(e_hat**2) > 1e-20 * np.sum(y**2):
            return None                                # (nearly) noise-free: C not identifiable
        t1 = max(self._t0, th0 + nc)
        if N - t1 <= na + nb + nc:
            return None
        R = np.hstack([_regressors(y, u, na, nb, nk, t1), _lags(e_hat, range(1, nc + 1), t1)])
        theta = _solve_normal(R, y[t1:] - e_hat[t1:])
        c = stabilize_polynomial(np.concatenate([[1.0], theta[na + nb:]]))
        return np.concatenate([theta[:na + nb], c[1:]])

    # -- the fit
    def fit(self, data: Any) -> ARMAX:
        """Prediction-error fit on ``data`` (an IODataset, one input, one output); returns self.

        Raises
        ------
        ParameterError
            NaN samples, too few samples for the orders, a rank-deficient regressor.
        """
        u, y, Ts = _siso(data, "ARMAX.fit")
        na, nb, nc, nk = self.orders
        tol = float(self.tol)
        t0, d = self._t0, na + nb + nc
        check_samples("ARMAX.fit", len(y), t0, d, [na, nb, nc, nk])
        Phi = _regressors(y, u, na, nb, nk, t0)
        y0 = y[t0:]
        theta = self._start(y, u, y0, Phi)
        self.initial_params_ = theta.copy()
        e = self._errors(theta, y0, Phi)
        V = float(e @ e)
        floor = 1e-26 * float(y0 @ y0)         # a fit at rounding level: nothing left to gain
        mu = 0.0
        converged = False
        n_iter = stalled = 0
        for _ in range(self.max_iter):
            J = self._jacobian(theta, e, Phi)
            w, W, scale, g = _scaled_normal_equations(J, e)
            keep = w > w[-1] * 1e-13 if w[-1] > 0 else np.zeros(w.shape, bool)
            gw = W.T @ g
            # V - V after a full Gauss-Newton step: g^T (J^T J)^-1 g
            predicted = float(np.sum(gw[keep] ** 2 / w[keep]))
            if V <= floor or predicted <= tol * V:
                converged = True
                break
            accepted = projected = False
            for _ in range(40):
                step = -(W @ np.where(keep, gw / (w + mu), 0.0)) / scale
                cand = theta + step
                if nc:
                    c_raw = np.concatenate([[1.0], cand[na + nb:]])
                    c = stabilize_polynomial(c_raw)
                    projected = not np.array_equal(c, c_raw)
                    cand[na + nb:] = c[1:]
                e_new = self._errors(cand, y0, Phi)
                V_new = float(e_new @ e_new)
                if math.isfinite(V_new) and V_new < V:
                    accepted = True
                    break
                mu = max(mu * 10.0, 1e-6 * float(w[-1]))
            if not accepted:
                # no descent left: an unconstrained minimum to rounding, or a minimum
                # with C held at the stability boundary
                converged = projected or predicted <= 1e3 * tol * V
                break
            stalled = stalled + 1 if (V - V_new) <= tol * V else 0
            theta, e, V = cand, e_new, V_new
            n_iter += 1
            mu = mu / 10.0 if mu > 1e-12 * float(w[-1]) else 0.0
            if stalled >= 3:                      # e.g. C pressed against the boundary
                converged = True
                break
        # covariance lambda (psi^T psi)^-1 at the optimum
        J = self._jacobian(theta, e, Phi)
        w, W, scale, _ = _scaled_normal_equations(J, e)
        inv_w = np.where(w > w[-1] * 1e-13, 1.0 / np.where(w > 0, w, 1.0), 0.0)
        inv = (W * inv_w) @ W.T / np.outer(scale, scale)
        Neff = len(e)
        lam = V / (Neff - d)
        self._set_params(theta, lam * inv, lam, Ts)
        self.loss_ = V / Neff
        self.n_iter_ = n_iter
        self.converged_ = bool(converged)
        self.n_samples_ = len(y)
        return self
