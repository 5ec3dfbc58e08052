"""A two-mass joint fitted to a discrete polynomial model (ARX/ARMAX): G(q) = B(q)/A(q).

A polynomial model identified from a joint's torque-to-angle data cannot be turned
into the two-mass structure by a continuous-time conversion: its zeros include the
sampling zeros and its orders need not match (Henriksson 2000, sec. 4.3, Appendix
B.1). Instead this module fits the transfer function of the two-mass structure,
eq. (4.4) with the seven grey-box parameters of (4.5) solved from it by the
coefficient matching (4.6), so that its exact zero-order-hold sampling at the
polynomial model's Ts has the same frequency response as B/A, and reports how
closely it does: the relative residual

    r = sqrt( mean_k |G_fit(e^{j w_k Ts}) - G_poly(e^{j w_k Ts})|^2 / |G_poly(e^{j w_k Ts})|^2 )

over a logarithmic grid of frequencies w_k from 1 % to 90 % of the Nyquist frequency.
A polynomial model whose response no two-mass joint reproduces within
``max_residual`` is refused: identify the joint itself (grey-box PEM) instead.

References
----------
D. Henriksson, *Observer-based Impedance Control in Robotics*, MSc thesis, Lund
Institute of Technology, 2000, eqs. (4.4)-(4.6) and Appendix B.1.
L. Ljung, *System Identification: Theory for the User*, 2nd ed., Prentice Hall,
1999, sec. 7.3 and 8.5 (fitting a model to a frequency function).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .._core.errors import ParameterError
from ._two_mass import TransferParameters, TwoMassJoint

__all__ = ["TwoMassFit", "fit_two_mass", "MAX_FIT_RESIDUAL"]

#: Largest relative frequency-response residual accepted by default (10 % RMS).
MAX_FIT_RESIDUAL = 0.10
_N_FREQUENCIES = 200
_BAND = (0.01, 0.9)          # fractions of the Nyquist frequency


@dataclass(frozen=True)
class TwoMassFit:
    """A two-mass joint fitted to a polynomial model, with how well it fits.

    Attributes
    ----------
    model : TwoMassJoint
        The fitted joint; its theta satisfies the consistency relation of (4.5).
    residual : float
        Relative RMS frequency-response residual (0.02 = 2 %), see the module docstring.
    max_error : float
        Largest relative error on the grid.
    band : tuple of float
        (lowest, highest) frequency of the grid, rad/s.
    Ts : float
        The polynomial model's sample time (s).
    """

    model: TwoMassJoint
    residual: float
    max_error: float
    band: tuple[float, float]
    Ts: float

    def summary(self) -> str:
        """One line: residual, maximum error and band."""
        return (f"frequency-response residual {100 * self.residual:.3g} % RMS (max "
                f"{100 * self.max_error:.3g} %) over {self.band[0]:.3g}-{self.band[1]:.3g} rad/s")


def _polynomial_response(A: np.ndarray, B: np.ndarray, z_inv: np.ndarray) -> np.ndarray:
    # coefficients in powers of q^-1: A[0] + A[1] q^-1 + ...
    return np.polyval(B[::-1], z_inv) / np.polyval(A[::-1], z_inv)


def _sampled_response(Ac: np.ndarray, Bc: np.ndarray, Cc: np.ndarray, Ts: float,
                      z: np.ndarray) -> np.ndarray:
    """Frequency response of the zero-order-hold sampling of (Ac, Bc, Cc) at z."""
    n = Ac.shape[0]
    M = np.zeros((n + 1, n + 1))
    M[:n, :n], M[:n, n] = Ac * Ts, Bc * Ts
    import scipy.linalg

    E = scipy.linalg.expm(M)            # exact ZOH: [Phi, Gamma; 0, 1] (Van Loan)
    Ad, Bd = E[:n, :n], E[:n, n]
    Z = z[:, None, None] * np.eye(n) - Ad
    return (np.linalg.solve(Z, np.broadcast_to(Bd, (z.size, n))[..., None])[..., 0] @ Cc)


def _tf_response(p: np.ndarray, Ts: float, z: np.ndarray) -> np.ndarray:
    """ZOH-sampled response of (4.4) at z by partial fractions: every mode r/(s - l)
    samples to r (e^(l Ts) - 1)/l / (z - e^(l Ts)), exactly (no expm in the fit loop)."""
    K, inv_T, zz, wz, zp, wp = p
    den = np.polymul([1.0, inv_T, 0.0], [1.0, 2 * zp * wp, wp * wp])
    poles = np.roots(den).astype(complex)
    scale = max(float(np.max(np.abs(poles))), 1.0)
    gaps = np.abs(poles[:, None] - poles[None, :]) + np.eye(4) * scale
    if gaps.min() < 1e-6 * scale:                        # repeated poles: the general path
        return _sampled_response(*_tf_realisation(p), Ts, z)
    num = K * np.array([1.0, 2 * zz * wz, wz * wz])
    residues = np.polyval(num, poles) / np.polyval(np.polyder(den), poles)
    phi = np.exp(poles * Ts)
    small = np.abs(poles) * Ts < 1e-12
    gamma = np.where(small, Ts, (phi - 1) / np.where(small, 1.0, poles))
    return (residues * gamma / (z[:, None] - phi)).sum(axis=1)


def _tf_realisation(p: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Controllable canonical realisation of (4.4) for p = (K, 1/T, zz, wz, zp, wp)."""
    K, inv_T, zz, wz, zp, wp = p
    den = np.polymul([1.0, inv_T, 0.0], [1.0, 2 * zp * wp, wp * wp])     # s (s + 1/T)(...)
    num = K * np.array([1.0, 2 * zz * wz, wz * wz])
    a = den[1:]
    Ac = np.zeros((4, 4))
    Ac[0, :] = -a
    Ac[1:, :-1] = np.eye(3)
    Bc = np.array([1.0, 0.0, 0.0, 0.0])
    Cc = np.concatenate([[0.0], num])
    return Ac, Bc, Cc


def _unpack(x: np.ndarray) -> np.ndarray:
    # K, 1/T, wz, wp on a log scale (positive); damping ratios as they are
    return np.array([math.exp(x[0]), math.exp(x[1]), x[2], math.exp(x[3]), x[4], math.exp(x[5])])


def _starts(A: np.ndarray, B: np.ndarray, Ts: float) -> list[tuple[float, float, float, float, float]]:
    """(1/T, zz, wz, zp, wp) start values from the discrete poles and zeros."""
    nyquist = math.pi / Ts
    with np.errstate(divide="ignore", invalid="ignore"):
        poles = np.log(np.roots(A).astype(complex)) / Ts
        Bz = np.trim_zeros(B, "f")
        zeros = np.log(np.roots(Bz).astype(complex)) / Ts if Bz.size > 1 else np.array([])
    poles, zeros = poles[np.isfinite(poles)], zeros[np.isfinite(zeros)]

    def pairs(roots):
        return [(-r.real / abs(r), abs(r)) for r in roots
                if r.imag > 1e-6 * abs(r) and 0 < abs(r) < 0.95 * nyquist]

    pole_pairs = pairs(poles) or [(0.1, f * nyquist) for f in (0.1, 0.3, 0.6)]
    reals = sorted(-r.real for r in poles if abs(r.imag) <= 1e-6 * max(abs(r), 1.0))
    inv_Ts = [r for r in reals if r > 1e-3] or [1.0, 10.0]
    starts = []
    for zp, wp in pole_pairs:
        zero_pairs = [(zz, wz) for zz, wz in pairs(zeros) if wz < wp]
        zero_pairs += [(0.1, f * wp) for f in (0.4, 0.65, 0.85)]
        for zz, wz in zero_pairs:
            for inv_T in inv_Ts[:2]:
                starts.append((inv_T, min(max(zz, 0.01), 0.9), wz, min(max(zp, 0.01), 0.9), wp))
    return starts


def fit_two_mass(A, B, Ts: float, *, name: str = "") -> TwoMassFit:
    """Fit a two-mass joint (4.4)-(4.6) to the discrete model ``A(q) y = B(q) u``.

    Parameters
    ----------
    A : array_like
        ``[1, a1, .., a_na]``, coefficients of A in powers of q^-1 (monic).
    B : array_like
        ``[0, .., b1, .., b_nb]``, coefficients of B in powers of q^-1 (nk leading zeros).
    Ts : float
        Sample time of the polynomial model (s), > 0.
    name : str
        Name of the fitted joint.

    Returns
    -------
    TwoMassFit
        The joint and its residual; the caller decides whether the residual is
        acceptable (:data:`MAX_FIT_RESIDUAL`).

    Raises
    ------
    ParameterError
        Non-finite or non-monic polynomials, Ts <= 0, or no two-mass joint at all
        (the best transfer function has no positive inertia ratio, (4.6)).

    References
    ----------
    Henriksson 2000, eqs. (4.4)-(4.6); Ljung 1999, sec. 7.3.
    """
    A = np.asarray(A, dtype=float).ravel()
    B = np.asarray(B, dtype=float).ravel()
    if A.size < 2 or not np.all(np.isfinite(A)) or A[0] != 1.0:
        raise ParameterError(f"A = {A.tolist()!r}: expected a monic polynomial [1, a1, ..] of finite numbers")
    if B.size < 1 or not np.all(np.isfinite(B)) or not np.any(B):
        raise ParameterError(f"B = {B.tolist()!r}: expected finite numbers, not all zero")
    if not (isinstance(Ts, (int, float)) and math.isfinite(Ts) and Ts > 0):
        raise ParameterError(f"Ts = {Ts!r}: expected a number > 0 (s)")
    nyquist = math.pi / Ts
    w = np.geomspace(_BAND[0] * nyquist, _BAND[1] * nyquist, _N_FREQUENCIES)
    z = np.exp(1j * w * Ts)
    H = _polynomial_response(A, B, 1 / z)
    if not np.all(np.isfinite(H)) or np.any(H == 0):
        raise ParameterError("the polynomial model has a pole or a zero on the unit circle "
                             "in the fitted band: expected a frequency response to fit")
    weight = 1.0 / np.abs(H)

    def response(p: np.ndarray) -> np.ndarray:
        return _tf_response(p, Ts, z)

    # frequencies between 1e-4 and 2 Nyquist, damping ratios 0..1.5: outside, a penalty
    # that grows with the distance keeps Levenberg-Marquardt where expm stays cheap
    log_w = (math.log(1e-4 * nyquist), math.log(2 * nyquist))
    lower = np.array([-300.0, log_w[0], 0.0, log_w[0], 0.0, log_w[0]])
    upper = np.array([300.0, log_w[1], 1.5, log_w[1], 1.5, log_w[1]])

    def residuals(x: np.ndarray) -> np.ndarray:
        inside = np.clip(x, lower, upper)
        outside = float(np.sum(np.abs(x - inside)))
        try:
            with np.errstate(all="ignore"):
                e = (response(_unpack(inside)) - H) * weight
        except np.linalg.LinAlgError:       # a pole of the candidate on the grid
            e = np.array([np.nan])
        if not np.all(np.isfinite(e)):
            return np.full(2 * w.size, 1e6)
        return np.concatenate([e.real, e.imag]) * (1.0 + 10.0 * outside) + outside

    best = None
    import scipy.optimize  # ~0.3 s to import: only when a polynomial model is fitted

    for inv_T, zz, wz, zp, wp in _starts(A, B, Ts):
        # K enters linearly: its least-squares value for the other start values
        g = response(np.array([1.0, inv_T, zz, wz, zp, wp])) * weight
        K = float(np.real(np.vdot(g, H * weight)) / np.vdot(g, g).real)
        if not K > 0:
            continue
        x0 = np.array([math.log(K), math.log(inv_T), zz, math.log(wz), zp, math.log(wp)])
        x0 = np.clip(x0, lower, upper)
        # a short run from every start, then the best one to convergence
        sol = scipy.optimize.least_squares(residuals, x0, method="lm", max_nfev=80)
        if best is None or sol.cost < best.cost:
            best = sol
    if best is None:
        raise ParameterError("the polynomial model's gain has the wrong sign for a joint "
                             "(torque to motor angle): expected a positive gain 1/J1")
    best = scipy.optimize.least_squares(residuals, best.x, method="lm", max_nfev=600,
                                        xtol=1e-10, ftol=1e-10)
    K, inv_T, zz, wz, zp, wp = _unpack(np.clip(best.x, lower, upper))
    try:
        model = TwoMassJoint.from_transfer_parameters(
            TransferParameters(K, 1.0 / inv_T, zz, wz, zp, wp), name=name)
    except ParameterError as exc:
        tf_residual = math.sqrt(2 * best.cost / w.size)
        raise ParameterError(f"the best transfer function (4.4) (frequency-response residual "
                             f"{100 * tf_residual:.3g} % RMS) is no two-mass joint: {exc}") from None
    # the residual of the joint itself (its own (4.4), not the optimiser's parameters)
    try:
        tp = model.transfer_parameters()
        G = _tf_response(np.array([tp.K, 1.0 / tp.T, tp.zz, tp.wz, tp.zp, tp.wp]), Ts, z)
    except ParameterError:                  # no complex pole pair: the state space itself
        G = _sampled_response(model.A, model.B, model.C, Ts, z)
    error = np.abs(G - H) * weight
    return TwoMassFit(model=model, residual=float(np.sqrt(np.mean(error ** 2))),
                      max_error=float(error.max()), band=(float(w[0]), float(w[-1])), Ts=float(Ts))
