"""Separation certificate of observer-based LQR feedback, thesis eqs. (6.4)-(6.7).

With the observer error x~ = x - xhat and the control error of the extended
system (6.4), the loop under u = -L xhat has the dynamics matrix

    As = [ A - B L   -B L   B ]
         [    0     A - Ko C 0 ]
         [   -L       -L     0 ]

A quadratic Lyapunov function V(X) = X^T Ps X with dV/dt = -X^T Qs X,
Ps = Ps^T > 0 and Qs = blkdiag(Q, 0), Q = Q^T > 0, proves stability and the
separation property (6.5)-(6.7).  Appendix B.4 (``compute_fb``) builds Ps in
closed form from the Riccati solution Pc and one Lyapunov equation; this module
transcribes it and checks the result.

References
----------
Henriksson 2000, eqs. (6.1)-(6.7) and Appendix B.4 (``compute_fb``); the
procedure is from R. Johansson and A. Robertsson, "Observer-based SPR feedback
control system design", submitted to NOLCOS 2001 (the thesis' ref. [7]).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .._core.validate import frozen
from scipy import linalg

from .._core.errors import ParameterError
from ..control import ObserverDesign, StateFeedbackDesign

__all__ = ["SeparationCertificate", "separation_certificate"]

#: Default relative margin for "positive definite" (see :func:`separation_certificate`).
DEFAULT_RTOL = 1e-12
#: A margin must also exceed this multiple of the largest relative residual.
RESIDUAL_FACTOR = 10.0


def _sym(M: np.ndarray) -> np.ndarray:
    return 0.5 * (M + M.T)


def _scaled_min_eigenvalue(M: np.ndarray) -> float:
    """Smallest eigenvalue of D^-1/2 M D^-1/2, D = diag(M); -inf if some M_ii <= 0.

    The congruence keeps the inertia (Sylvester), so the sign says whether M is
    positive definite, and the value is a relative margin: M stays positive
    definite under any symmetric perturbation E with |E_ij| < margin sqrt(M_ii M_jj) / n.
    """
    d = np.diag(M)
    if not np.all(d > 0):
        return -np.inf
    s = 1.0 / np.sqrt(d)
    return float(np.linalg.eigvalsh(_sym(M * s[:, None] * s[None, :]))[0])


def _rel(residual: np.ndarray, *terms: np.ndarray) -> float:
    scale = sum(np.linalg.norm(t) for t in terms)
    return float(np.linalg.norm(residual) / scale) if scale > 0 else float(np.linalg.norm(residual))


@dataclass(frozen=True, eq=False)
class SeparationCertificate:
    """The Lyapunov function of Appendix B.4 for an observer-based LQR loop.

    Attributes
    ----------
    P : ndarray (2n, 2n)
        [[Pc, Pco], [Pco^T, Po]], symmetrised.
    Q : ndarray (2n, 2n)
        [[Qcc, Qco], [Qco^T, Qo]], symmetrised.
    Ps : ndarray (2n+1, 2n+1)
        blkdiag(P, R): the Lyapunov matrix of the extended system (6.5).
    Qs : ndarray (2n+1, 2n+1)
        -(Ps As + As^T Ps); equals blkdiag(Q, 0) in exact arithmetic (6.6)-(6.7).
    As : ndarray (2n+1, 2n+1)
        Dynamics of the extended state [x, x~, control error] (6.4).
    min_eigenvalue_P, min_eigenvalue_Q : float
        Smallest eigenvalues of P and Q.
    margin_P, margin_Q : float
        Smallest eigenvalues of the unit-diagonal scalings D^-1/2 M D^-1/2
        (D = diag(M)): scale-free measures of how far P and Q are from singular.
    rtol : float
        The requested relative margin.
    threshold : float
        The margin used: ``max(rtol, 10 * largest residual)``.
    positive_definite : bool
        ``margin_P > threshold and margin_Q > threshold``: the certificate holds.
    lyapunov_residual : float
        Relative residual of AK^T Po + Po AK + (Qo - 2 L^T R L) = 0.
    riccati_residual : float
        Relative residual of the Riccati equation (6.2) for Pc.
    extended_residual : float
        Relative residual of Ps As + As^T Ps + blkdiag(Q, 0) = 0, eqs. (6.6)-(6.7).
    feedback : StateFeedbackDesign
    observer : ObserverDesign
        The designs the certificate is for.

    Notes
    -----
    In exact arithmetic Q is positive definite whenever Qc is (Qcc > 0 and the
    Schur complement of Qcc in Q is 2 L^T R L + Qc).  Ps is then positive
    semidefinite for every stable observer: with Qc > 0, Kalman's identity gives
    |1 + L (jwI - A)^-1 B| > 1, so L (sI - A + B L)^-1 B has a positive real part
    on the imaginary axis, As is Hurwitz, and Ps is the unique solution of
    Ps As + As^T Ps = -blkdiag(Q, 0).  The numerical check therefore matters
    where the matrices are too ill-conditioned for positivity to be established
    at double precision (very slow or very fast observers, nearly singular Qc).
    """

    P: np.ndarray
    Q: np.ndarray
    Ps: np.ndarray
    Qs: np.ndarray
    As: np.ndarray
    min_eigenvalue_P: float
    min_eigenvalue_Q: float
    margin_P: float
    margin_Q: float
    rtol: float
    threshold: float
    positive_definite: bool
    lyapunov_residual: float
    riccati_residual: float
    extended_residual: float
    feedback: StateFeedbackDesign
    observer: ObserverDesign

    @property
    def residuals(self) -> dict[str, float]:
        """The three relative residuals by name."""
        return {"lyapunov": self.lyapunov_residual, "riccati": self.riccati_residual,
                "extended": self.extended_residual}

    def verify(self, tol: float = 1e-9) -> bool:
        """True if every residual is below ``tol`` and P, Q are positive definite.

        The extended residual is recomputed here from ``Ps``, ``As`` and ``Q``,
        independently of the stored ``Qs``.
        """
        n2 = self.Q.shape[0]
        Qt = np.zeros_like(self.Qs)
        Qt[:n2, :n2] = self.Q
        ext = _rel(self.Ps @ self.As + self.As.T @ self.Ps + Qt, self.Ps @ self.As, Qt)
        return bool(self.positive_definite and ext <= tol
                    and self.lyapunov_residual <= tol and self.riccati_residual <= tol)


def separation_certificate(model, feedback: StateFeedbackDesign, observer: ObserverDesign, *,
                           rtol: float = DEFAULT_RTOL) -> SeparationCertificate:
    """Lyapunov certificate of stability and separation for u = -L xhat (``compute_fb``).

    Follows Appendix B.4 line by line::

        Qcc = Qc + Pc B R^-1 B^T Pc,   AL = A - B L,   AK = A - Ko C
        Pco = B (B^T B)^-1 R L
        Qco = -(Pco AK + AL^T Pco) + L^T R L
        Qo  = Qco^T Qcc^-1 Qco + 2 L^T R L + Qc
        Po  = lyap(AK^T, Qo - 2 L^T R L)      i.e. AK^T Po + Po AK + Qo - 2 L^T R L = 0
        P = [Pc Pco; Pco^T Po],  Q = [Qcc Qco; Qco^T Qo]
        As = [AL -B L B; 0 AK 0; -L -L 0],  Ps = blkdiag(P, R),  Qs = -(Ps As + As^T Ps)

    (MATLAB's ``lyap(A, Q)`` solves A X + X A^T + Q = 0, so ``lyap(AK', W)`` is
    ``scipy.linalg.solve_continuous_lyapunov(AK.T, -W)``.)

    Parameters
    ----------
    model : TwoMassJoint
        The plant (``A``, ``B``, ``C``); single input, single output.
    feedback : StateFeedbackDesign
        L, Pc, Qc and R, from :func:`forcekit.control.lqr_design` for this model.
    observer : ObserverDesign
        The observer gain Ko.
    rtol : float
        P and Q count as positive definite when the smallest eigenvalue of their
        unit-diagonal scaling D^-1/2 M D^-1/2 (their *margin*) exceeds
        ``threshold = max(rtol, 10 r)``, r the largest relative residual of the
        Riccati, Lyapunov and extended equations.  The scaling makes the test
        independent of units (M stays positive definite under any symmetric
        perturbation E with |E_ij| < margin sqrt(M_ii M_jj) / n); the residual
        term refuses margins smaller than the errors the solves leave in the
        entries.  Default 1e-12: on the thesis' plant the margins computed
        down to about 1e-13 do not move (to three digits) when L and Ko are
        perturbed by 1e-14 relative, so they are numbers, not rounding noise.
        For the thesis' designs (K = 5 ... 40, observer radius 110) margin_Q is
        about 1e-6 and margin_P about 1e-2; a 0.5 rad/s or a 3000 rad/s
        Butterworth observer falls below the threshold.  The smallest
        eigenvalues of P and Q themselves are reported but not used: their
        rounding error is eps times the largest eigenvalue (up to 1e17 for
        slow observers), which can make them negative for a positive definite
        matrix.

    Returns
    -------
    SeparationCertificate

    Raises
    ------
    ParameterError
        Designs of the wrong type or for another model, an unstable observer, or
        Qcc numerically singular (the procedure needs Qc > 0, thesis sec. 6.2).

    References
    ----------
    Henriksson 2000, eqs. (6.4)-(6.7) and Appendix B.4 (``compute_fb``);
    Johansson and Robertsson, "Observer-based SPR feedback control system
    design" (thesis ref. [7]) for the construction.
    """
    if not isinstance(feedback, StateFeedbackDesign):
        raise ParameterError(f"feedback = {feedback!r}: expected a StateFeedbackDesign")
    if not isinstance(observer, ObserverDesign):
        raise ParameterError(f"observer = {observer!r}: expected an ObserverDesign")
    if not (isinstance(rtol, (int, float)) and 0 <= rtol < 1):
        raise ParameterError(f"rtol = {rtol!r}: expected a number in [0, 1)")
    A = np.asarray(model.A, float)
    n = A.shape[0]
    B = np.asarray(model.B, float).reshape(n, 1)
    C = np.asarray(model.C, float).reshape(1, n)
    if feedback.L.shape != (n,) or observer.Ko.shape != (n,):
        raise ParameterError(
            f"feedback.L has shape {feedback.L.shape}, observer.Ko {observer.Ko.shape}: "
            f"expected ({n},) for this model")
    if not (np.allclose(feedback.A, A, rtol=1e-12, atol=0) and np.allclose(feedback.B, B.ravel(), rtol=1e-12, atol=0)):
        raise ParameterError("feedback was designed for another model (its A, B differ from model.A, model.B)")
    R = float(feedback.R)
    Pc, Qc = np.asarray(feedback.Pc, float), np.asarray(feedback.Qc, float)
    L = np.asarray(feedback.L, float).reshape(1, n)
    Ko = np.asarray(observer.Ko, float).reshape(n, 1)
    AL, AK = A - B @ L, A - Ko @ C
    eig_k = np.linalg.eigvals(AK)
    if not np.all(eig_k.real < 0):
        raise ParameterError(f"observer poles {np.sort_complex(eig_k)}: expected A - Ko C stable")

    Qcc = _sym(Qc + Pc @ B @ B.T @ Pc / R)
    m_cc = _scaled_min_eigenvalue(Qcc)
    if not m_cc > max(rtol, DEFAULT_RTOL):
        raise ParameterError(
            f"Qcc = Qc + Pc B R^-1 B^T Pc is singular (scaled smallest eigenvalue {m_cc:.3g}) for "
            f"Qc = diag{tuple(np.round(np.diag(Qc), 12))}: the procedure needs Qc positive definite "
            "(thesis sec. 6.2), e.g. q3, q4 > 0")
    LRL = R * (L.T @ L)
    Pco = B @ np.linalg.solve(B.T @ B, R * L)
    Qco = -(Pco @ AK + AL.T @ Pco) + LRL
    Qo = _sym(Qco.T @ np.linalg.solve(Qcc, Qco) + 2.0 * LRL + Qc)
    W = Qo - 2.0 * LRL
    Po = _sym(linalg.solve_continuous_lyapunov(AK.T, -W))
    P = _sym(np.block([[Pc, Pco], [Pco.T, Po]]))
    Q = _sym(np.block([[Qcc, Qco], [Qco.T, Qo]]))
    Z = np.zeros
    As = np.block([[AL, -B @ L, B], [Z((n, n)), AK, Z((n, 1))], [-L, -L, Z((1, 1))]])
    Ps = linalg.block_diag(P, R)
    Qs = -(Ps @ As + As.T @ Ps)

    lyap_res = _rel(AK.T @ Po + Po @ AK + W, AK.T @ Po, W)
    ric_res = _rel(A.T @ Pc + Pc @ A - Pc @ B @ B.T @ Pc / R + Qc, A.T @ Pc, Pc @ B @ B.T @ Pc / R, Qc)
    Qt = np.zeros_like(Qs)
    Qt[:2 * n, :2 * n] = Q
    ext_res = _rel(Qs - Qt, Ps @ As, Qt)
    mP, mQ = _scaled_min_eigenvalue(P), _scaled_min_eigenvalue(Q)
    threshold = max(float(rtol), RESIDUAL_FACTOR * max(lyap_res, ric_res, ext_res))
    return SeparationCertificate(
        P=frozen(P, float), Q=frozen(Q, float), Ps=frozen(Ps, float), Qs=frozen(Qs, float), As=frozen(As, float),
        min_eigenvalue_P=float(np.linalg.eigvalsh(P)[0]),
        min_eigenvalue_Q=float(np.linalg.eigvalsh(Q)[0]),
        margin_P=mP, margin_Q=mQ, rtol=float(rtol), threshold=threshold,
        positive_definite=bool(mP > threshold and mQ > threshold),
        lyapunov_residual=lyap_res, riccati_residual=ric_res, extended_residual=ext_res,
        feedback=feedback, observer=observer)

