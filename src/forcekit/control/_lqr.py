"""LQR state feedback with stiffness and damping weights, chapter 6.

    L = R^-1 B^T Pc,   Pc A + A^T Pc - Pc B R^-1 B^T Pc + Qc = 0,
    Qc = diag(K, D, q3, q4)                                           (6.1)-(6.2)

K penalises the motor position and sets the stiffness, D the motor velocity and
the damping; a large R gives a smooth control signal (the thesis uses 1000).

References
----------
Henriksson 2000, eqs. (6.1)-(6.2), (6.8)-(6.10) and Appendix B.4 (compute_fb).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .._core import validate as v
from .._core.lazy import lazy_module
from .._core.errors import ParameterError

linalg = lazy_module("scipy.linalg")   # imported on first use: reading a scenario needs none

__all__ = ["StateFeedbackDesign", "lqr_design", "check_weights"]


@dataclass(frozen=True, eq=False)
class StateFeedbackDesign:
    """An LQR state feedback for the two-mass joint.

    Attributes
    ----------
    L : ndarray (4,)
        Feedback gain, u = -L x (Nm per state unit).
    Pc : ndarray (4, 4)
        Riccati solution.
    Qc : ndarray (4, 4)
        State weight; ``K = Qc[0, 0]``, ``D = Qc[1, 1]``.
    R : float
        Control weight.
    closed_loop_poles : ndarray (4,) complex
        Eigenvalues of A - B L (rad/s).
    c : float
        Force scaling (l1 + l3) / K of eq. (6.8): K keeps the stationary meaning
        of eq. (5.6) (N/rad) under u = -L x - c F.
    lr : float
        Reference gain of eq. (6.10): unit stationary gain from r to the arm
        position under u = -L x + lr r.
    A, B : ndarray
        The model the design was made for.
    """

    L: np.ndarray
    Pc: np.ndarray
    Qc: np.ndarray
    R: float
    closed_loop_poles: np.ndarray
    c: float
    lr: float
    A: np.ndarray
    B: np.ndarray

    @property
    def K(self) -> float:
        return float(self.Qc[0, 0])

    @property
    def D(self) -> float:
        return float(self.Qc[1, 1])

    @property
    def servo_stiffness(self) -> float:
        """l1 + l3 (Nm/rad): the torque the loop returns per rad of static deflection."""
        return float(self.L[0] + self.L[2])


def check_weights(Q, R, n: int) -> tuple[np.ndarray, float]:
    """Validate the LQR weights: Q symmetric positive semidefinite, R > 0."""
    Q = v.matrix("Qc", Q, (n, n))
    if not np.allclose(Q, Q.T, rtol=1e-12, atol=1e-12):
        raise ParameterError(f"Qc = {Q.tolist()}: expected a symmetric matrix")
    eig = np.linalg.eigvalsh(Q)
    if eig.min() < -1e-12 * max(1.0, abs(eig).max()):
        raise ParameterError(f"Qc has eigenvalue {eig.min():.3g}: expected positive semidefinite")
    R = np.asarray(R, dtype=float)
    if R.size != 1 or not np.isfinite(R).all() or float(R.reshape(-1)[0]) <= 0:
        raise ParameterError(f"R = {R.tolist()!r}: expected a positive definite (scalar) control weight")
    return Q, float(R.reshape(-1)[0])


def _check_controllable(A, B) -> None:
    n = A.shape[0]
    ctrb = np.column_stack([np.linalg.matrix_power(A, i) @ B for i in range(n)])
    s = np.linalg.svd(ctrb, compute_uv=False)
    if s[-1] <= 1e-10 * s[0]:
        raise ParameterError(
            f"the model is not controllable from the torque (controllability matrix rank "
            f"{int(np.sum(s > 1e-10 * s[0]))} < {n}): no state feedback places all poles")


def lqr_design(model, K: float, D: float, R: float = 1000.0, q3: float = 0.01,
               q4: float = 0.01, *, Qc=None) -> StateFeedbackDesign:
    """LQR feedback with Qc = diag(K, D, q3, q4), eqs. (6.1)-(6.2).

    Parameters
    ----------
    model : TwoMassJoint
        The plant (``A`` 4 x 4, ``B``), states x = [phi1, w1, phi2, w2].
    K, D : float
        Weights on motor position and velocity (>= 0); K also sets c = (l1 + l3)/K.
    R : float
        Weight on the torque (> 0); the thesis uses 1000.
    q3, q4 : float
        Weights on arm position and velocity (thesis: 0.01).
    Qc : array_like (4, 4), optional
        A full state weight instead of the diagonal; K is then Qc[0, 0].

    Returns
    -------
    StateFeedbackDesign

    Raises
    ------
    ParameterError
        A model that is not the four-state two-mass joint, Qc not positive
        semidefinite, R not positive, an uncontrollable model, or weights for
        which the Riccati equation has no stabilising solution (a closed-loop
        pole with real part >= -1e-9 max(1, max |pole|) counts as not stabilising).

    References
    ----------
    Henriksson 2000, eqs. (6.1)-(6.2); for K = 40, D = 1, R = 1000 on (4.7):
    c = 0.005 (sec. 6.3).
    """
    A, B = np.asarray(model.A, float), np.asarray(model.B, float).reshape(-1, 1)
    if A.shape != (4, 4) or B.shape != (4, 1):
        raise ParameterError(
            f"model with A of shape {A.shape} and B of shape {B.shape[:1]}: lqr_design needs the "
            "two-mass layout (x = [phi1, w1, phi2, w2]) for the force scaling c and the reference gain lr")
    n = A.shape[0]
    if Qc is None:
        weights = [v.nonnegative(name, val) for name, val in (("K", K), ("D", D), ("q3", q3), ("q4", q4))]
        Qc = np.diag(weights)
    Q, R = check_weights(Qc, R, n)
    _check_controllable(A, B)
    diagonal = not np.any(Q - np.diag(np.diag(Q)))
    q_text = f"diag{tuple(float(q) for q in np.diag(Q))}" if diagonal else f"{Q.tolist()}"
    try:
        Pc = linalg.solve_continuous_are(A, B, Q, np.array([[R]]))
    except (linalg.LinAlgError, ValueError) as exc:
        raise ParameterError(
            f"the Riccati equation (6.2) has no stabilising solution for Qc = {q_text}, "
            f"R = {R}: expected (A, Qc^1/2) detectable ({exc})") from None
    L = (B.T @ Pc).reshape(-1) / R
    poles = np.linalg.eigvals(A - np.outer(B, L))
    # a pole on the imaginary axis to rounding (an unweighted rigid-body mode comes
    # out at about -1e-13) is not a stabilising design: require a relative margin
    margin = 1e-9 * max(1.0, float(np.abs(poles).max()))
    if not np.all(poles.real < -margin):
        worst = poles[np.argmax(poles.real)]
        raise ParameterError(
            f"Qc = {q_text}, R = {R}: the LQR loop is not stabilising (closed-loop pole {worst:.3g}, "
            f"real part >= -{margin:.3g}); expected weights that make (A, Qc^1/2) detectable, "
            "e.g. a positive weight v^T Qc v on the rigid-body mode v = [1, 0, 1, 0] (K + q3 for a "
            "diagonal Qc)")
    K_w = float(Q[0, 0])
    servo = float(L[0] + L[2])
    c = servo / K_w if K_w > 0 else float("nan")
    # unit stationary gain r -> arm position: lr = 1 / (e3^T (-(A - B L))^-1 B)
    try:
        g0 = float(np.linalg.solve(-(A - np.outer(B, L)), B.reshape(-1))[2])
    except np.linalg.LinAlgError:
        raise ParameterError(
            f"Qc = {q_text}, R = {R}: A - B L is singular, the LQR loop is not stabilising") from None
    lr = 1.0 / g0
    return StateFeedbackDesign(L=v.frozen(L), Pc=v.frozen(Pc), Qc=v.frozen(Q), R=R,
                               closed_loop_poles=v.frozen(np.sort_complex(poles)), c=c, lr=lr,
                               A=v.frozen(A), B=v.frozen(B.reshape(-1)))
