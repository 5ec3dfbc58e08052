"""Structural (local) identifiability from the input-output transfer function.

With the motor torque as input and the motor angle as the only output, every
piece of information the data can give about a linear model is its transfer
function.  A parameterisation is locally identifiable at a point if and only if
the map from the parameters to the (normalised) transfer-function coefficients
has full column rank there; the null space of its Jacobian holds the parameter
directions no experiment can resolve.

For the two-mass joint the transfer function (4.4) has six free coefficients
(numerator ``K``, ``K 2 zz wz``, ``K wz^2``; denominator ``a3, a2, a1`` of
``s (s^3 + a3 s^2 + a2 s + a1)``).  The seven-theta form (4.5) therefore has one
unidentifiable direction at every point; the six physical parameters
(J1, J2, k, d, D1, D2) are identifiable.

References
----------
Henriksson 2000, eqs. (4.4)-(4.6).
E. Walter, L. Pronzato, *Identification of Parametric Models from Experimental
Data*, Springer 1997, ch. 2 (structural identifiability).
J. R. R. A. Martins, P. Sturdza, J. J. Alonso, "The complex-step derivative
approximation", ACM TOMS 29(3), 2003.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from .._core.validate import _fail, frozen

__all__ = ["IdentifiabilityResult", "structural_identifiability", "transfer_coefficients",
           "theta_parameterisation", "physical_parameterisation", "two_mass_identifiability",
           "THETA_NAMES", "PHYSICAL_NAMES"]

THETA_NAMES = ("th1", "th2", "th3", "th4", "th5", "th6", "th7")
PHYSICAL_NAMES = ("J1", "J2", "k", "d", "D1", "D2")

#: Default relative tolerance on the singular values (of the scaled Jacobian).
DEFAULT_RTOL = 1e-7


def theta_parameterisation(theta) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(A, B, C, D) of the seven-theta form (4.5); complex input is kept complex.

    References
    ----------
    Henriksson 2000, eq. (4.5).
    """
    t1, t2, t3, t4, t5, t6, t7 = (theta[i] for i in range(7))
    z = 0 * t1
    A = np.array([[z, z + 1, z, z], [t1, t2 + t3, -t1, -t2], [z, z, z, z + 1],
                  [t7, t6, -t7, t5 - t6]])
    B = np.array([[z], [t4], [z], [z]])
    return A, B, np.array([[1.0, 0.0, 0.0, 0.0]]), np.zeros((1, 1))


def physical_parameterisation(p) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(A, B, C, D) of (4.3) from (J1, J2, k, d, D1, D2); complex input is kept complex.

    References
    ----------
    Henriksson 2000, eq. (4.3).
    """
    J1, J2, k, d, D1, D2 = (p[i] for i in range(6))
    return theta_parameterisation((-k / J1, -d / J1, -D1 / J1, 1 / J1, -D2 / J2, d / J2, k / J2))


def _matrices(obj: Any) -> tuple[np.ndarray, ...]:
    """(A, B, C, D) from a tuple, a control.StateSpace or a TwoMassJoint."""
    if hasattr(obj, "theta") and hasattr(obj, "to_statespace"):
        return theta_parameterisation(obj.theta)
    if all(hasattr(obj, a) for a in ("A", "B", "C", "D")):
        return tuple(np.atleast_2d(np.asarray(getattr(obj, a))) for a in "ABCD")
    try:
        A, B, C, D = obj
    except (TypeError, ValueError):
        raise _fail("parameterisation result", obj,
                    "(A, B, C, D), a control.StateSpace or a TwoMassJoint") from None
    return tuple(np.atleast_2d(np.asarray(m)) for m in (A, B, C, D))


def transfer_coefficients(A, B, C, D) -> np.ndarray:
    """Coefficients of the SISO transfer function ``C (sI - A)^-1 B + D``, normalised.

    Returns ``[b_n, ..., b_0, a_{n-1}, ..., a_0]`` of
    ``(b_n s^n + ... + b_0) / (s^n + a_{n-1} s^{n-1} + ... + a_0)`` (monic
    denominator; ``2 n + 1`` numbers).  The Faddeev-LeVerrier recursion uses only
    products, sums and traces, so complex-step differentiation goes through it.

    References
    ----------
    F. R. Gantmacher, *The Theory of Matrices*, vol. 1, ch. IV sec. 4
    (Faddeev-LeVerrier); numerator ``C adj(sI - A) B``.
    """
    A, B, C, D = (np.atleast_2d(np.asarray(m)) for m in (A, B, C, D))
    n = A.shape[0]
    if A.shape != (n, n) or B.shape != (n, 1) or C.shape != (1, n) or D.shape != (1, 1):
        raise _fail("(A, B, C, D)", tuple(m.shape for m in (A, B, C, D)),
                    "a SISO system: A (n, n), B (n, 1), C (1, n), D (1, 1)")
    dtype = np.result_type(A, B, C, D, float)
    eye = np.eye(n, dtype=dtype)
    M = np.zeros((n, n), dtype=dtype)
    c = [np.ones((), dtype=dtype)]            # c[0] = 1: coefficient of s^n
    num = []                                  # C M_k B: coefficient of s^(n-k)
    for k in range(1, n + 1):
        M = A @ M + c[-1] * eye
        num.append((C @ M @ B)[0, 0])
        c.append(-np.trace(A @ M) / k)
    den = c[1:]                               # a_{n-1} ... a_0
    d = D[0, 0]
    numerator = [d] + [num[k] + d * den[k] for k in range(n)]
    return np.array(numerator + den, dtype=dtype)


@dataclass(frozen=True, eq=False)
class IdentifiabilityResult:
    """Local structural identifiability of a parameterisation at one point.

    Attributes
    ----------
    names : tuple of str
        Parameter names.
    values : ndarray (n,)
        The point examined.
    coefficients : ndarray (m,)
        Normalised transfer-function coefficients there
        (:func:`transfer_coefficients`).
    jacobian : ndarray (m, n)
        d coefficients / d parameters (absolute units).
    scaled_jacobian : ndarray (m', n)
        Relative sensitivities ``(dc_i / c_i) / (dp_j / |p_j|)`` of the
        coefficients that vary (rows of coefficients fixed at zero dropped): the
        matrix whose singular values decide the rank.
    singular_values : ndarray
        Of ``scaled_jacobian``, descending.
    rank : int
        Number of singular values above ``rtol`` times the largest.
    null_space : ndarray (n - rank, n)
        Unit vectors (rows) in relative coordinates ``dp_j / |p_j|`` that leave
        the transfer function unchanged to first order.
    null_space_absolute : ndarray (n - rank, n)
        The same directions in absolute parameter units, normalised.
    rtol : float
        Tolerance on the singular values (relative to the largest).
    method : str
        'complex-step' or 'central'.
    notes : str
        Interpretation (filled in by :func:`two_mass_identifiability`).
    """

    names: tuple[str, ...]
    values: np.ndarray
    coefficients: np.ndarray
    jacobian: np.ndarray
    scaled_jacobian: np.ndarray
    singular_values: np.ndarray
    rank: int
    null_space: np.ndarray
    null_space_absolute: np.ndarray
    rtol: float
    method: str
    notes: str = ""

    @property
    def n_parameters(self) -> int:
        return len(self.names)

    @property
    def identifiable(self) -> bool:
        """True iff the Jacobian has full column rank (locally identifiable)."""
        return self.rank == self.n_parameters

    @property
    def n_coefficients(self) -> int:
        """Number of coefficients that vary with the parameters (rows of the scaled Jacobian)."""
        return int(self.scaled_jacobian.shape[0])

    def report(self) -> str:
        """A plain-text summary: rank, singular values and the null directions."""
        s = self.singular_values
        verdict = ("locally identifiable" if self.identifiable
                   else f"NOT identifiable: {self.n_parameters - self.rank} null direction(s)")
        lines = [
            f"Structural identifiability from the transfer function ({self.method} derivatives)",
            f"  parameters: {', '.join(f'{n} = {v:.6g}' for n, v in zip(self.names, self.values))}",
            f"  {self.n_coefficients} varying transfer-function coefficients, "
            f"{self.n_parameters} parameters",
            f"  singular values (relative sensitivities): {', '.join(f'{x:.3g}' for x in s)}",
            f"  rank {self.rank} of {self.n_parameters} (tolerance {self.rtol:g} x largest) "
            f"-> {verdict}",
        ]
        for i, (rel, ab) in enumerate(zip(self.null_space, self.null_space_absolute)):
            lines.append(f"  null direction {i + 1} (relative dp/|p|): "
                         + ", ".join(f"{n} {x:+.4f}" for n, x in zip(self.names, rel)))
            lines.append(f"  null direction {i + 1} (absolute dp, unit norm): "
                         + ", ".join(f"{n} {x:+.4f}" for n, x in zip(self.names, ab)))
        if self.notes:
            lines.append("  " + self.notes)
        return "\n".join(lines)


def _scaled_rows(Jc: np.ndarray, c0: np.ndarray) -> np.ndarray:
    """Rows of ``Jc`` (column-scaled Jacobian) as relative sensitivities of the coefficients.

    A coefficient is divided by its own magnitude.  Whether it is zero (and what
    its scale is then) is decided on the frequency-normalised polynomial: with
    ``w0 = max_k |a_k|^(1/(n-k))`` (about the largest pole's modulus) the
    coefficient of ``s^k`` is compared as ``c / w0^(n-k)`` with the largest of
    its polynomial.  Rows of zero coefficients that do not vary (below 1e-9 of
    their scale: rounding of the derivatives) are dropped.
    """
    n = (c0.size - 1) // 2
    powers = np.r_[np.arange(n, -1, -1), np.arange(n - 1, -1, -1)]
    den = c0[n + 1:]
    roots = [abs(a) ** (1.0 / (n - k)) for a, k in zip(den, powers[n + 1:]) if a != 0]
    w0 = max(roots) if roots else 1.0
    weight = w0 ** (n - powers).astype(float)
    norm = np.abs(c0) / weight
    group = np.r_[np.full(n + 1, max(norm[:n + 1].max(), 1e-300)),
                  np.full(n, max(norm[n + 1:].max(), 1.0))]
    zero = norm <= 1e-10 * group
    scale = np.where(zero, group * weight, np.abs(c0))
    S = Jc / scale[:, None]
    keep = np.abs(S).max(axis=1) > 1e-9
    return S[keep]


def _coefficients_of(fn: Callable, p: np.ndarray) -> np.ndarray:
    return transfer_coefficients(*_matrices(fn(p)))


def structural_identifiability(parameterisation_fn: Callable[[np.ndarray], Any],
                               theta0: Sequence[float], *, names: Sequence[str] | None = None,
                               method: str = "auto", rtol: float = DEFAULT_RTOL,
                               notes: str = "") -> IdentifiabilityResult:
    """Rank and null space of d(transfer-function coefficients)/d(parameters).

    Parameters
    ----------
    parameterisation_fn : callable
        Maps a parameter vector to ``(A, B, C, D)`` (SISO), a
        ``control.StateSpace`` or a :class:`~forcekit.models.TwoMassJoint`.
        For complex-step derivatives it must accept a complex vector and use
        only analytic operations (:func:`theta_parameterisation` and
        :func:`physical_parameterisation` do).
    theta0 : sequence of float
        The point examined.
    names : sequence of str, optional
        Parameter names (default p1, p2, ...).
    method : {'auto', 'complex-step', 'central'}
        'complex-step': exact to rounding, step ``1e-20 |p_j|``; 'central':
        central differences with the scale-aware step ``eps^(1/3) max(|p_j|,
        1e-8 max|p|)``; 'auto' tries complex-step and falls back to central
        differences when the function does not carry complex values through.
    rtol : float
        A singular value of the scaled Jacobian counts as zero below ``rtol``
        times the largest (default 1e-7: far above the rounding of either
        derivative, far below the smallest genuine sensitivity of the two-mass
        joint, about 0.1).
    notes : str
        Interpretation appended to the report.

    Returns
    -------
    IdentifiabilityResult

    Notes
    -----
    The Jacobian is scaled to relative sensitivities before the SVD, so the
    rank does not depend on the units of the parameters (th1 ~ 1e4 beside
    th2 ~ 1).  Coefficients that are zero at ``theta0`` are scaled by the norm
    of their row; coefficients that do not vary are dropped.

    References
    ----------
    Walter & Pronzato 1997, ch. 2; Martins et al. 2003 (complex step).
    """
    p0 = np.array(theta0, dtype=float).reshape(-1)
    n = p0.size
    if n == 0 or not np.all(np.isfinite(p0)):
        raise _fail("theta0", theta0, "a non-empty vector of finite numbers")
    if names is None:
        names = tuple(f"p{i + 1}" for i in range(n))
    names = tuple(str(x) for x in names)
    if len(names) != n:
        raise _fail("names", names, f"{n} names (one per parameter)")
    if method not in ("auto", "complex-step", "central"):
        raise _fail("method", method, "'auto', 'complex-step' or 'central'")
    if not (0 < rtol < 1):
        raise _fail("rtol", rtol, "a number in (0, 1)")
    c0 = np.real(_coefficients_of(parameterisation_fn, p0)).astype(float)
    J = None
    used = method
    if method in ("auto", "complex-step"):
        try:
            J = np.empty((c0.size, n))
            for j in range(n):
                h = 1e-20 * (abs(p0[j]) or 1.0)
                p = p0.astype(complex)
                p[j] += 1j * h
                cj = _coefficients_of(parameterisation_fn, p)
                if not np.iscomplexobj(cj):
                    raise TypeError("real result")
                J[:, j] = np.imag(cj) / h
            used = "complex-step"
        except (TypeError, ValueError) as exc:
            if method == "complex-step":
                raise _fail("parameterisation_fn", parameterisation_fn,
                            f"a function that carries complex parameters through ({exc})") from None
            J = None
    if J is None:
        used = "central"
        J = np.empty((c0.size, n))
        floor = 1e-8 * max(float(np.abs(p0).max()), 1e-300)
        for j in range(n):
            h = np.finfo(float).eps ** (1 / 3) * max(abs(p0[j]), floor)
            hi, lo = p0.copy(), p0.copy()
            hi[j] += h
            lo[j] -= h
            J[:, j] = (np.real(_coefficients_of(parameterisation_fn, hi))
                       - np.real(_coefficients_of(parameterisation_fn, lo))) / (2 * h)
    col = np.where(p0 != 0, np.abs(p0), 1.0)
    S = _scaled_rows(J * col[None, :], c0)
    _, s, vt = np.linalg.svd(S, full_matrices=True)
    rank = int(np.sum(s > rtol * s[0])) if s.size and s[0] > 0 else 0
    null_rel = vt[rank:].copy()
    null_abs = null_rel * col[None, :]
    for arr in (null_rel, null_abs):
        for i in range(arr.shape[0]):
            arr[i] /= np.linalg.norm(arr[i])
            k = int(np.argmax(np.abs(arr[i])))
            if arr[i, k] < 0:
                arr[i] = -arr[i]
    # null_abs and null_rel describe the same direction: align their signs
    for i in range(null_rel.shape[0]):
        if np.dot(null_abs[i] / col, null_rel[i]) < 0:
            null_abs[i] = -null_abs[i]
    return IdentifiabilityResult(
        names=names, values=frozen(p0), coefficients=frozen(c0), jacobian=frozen(J),
        scaled_jacobian=frozen(S), singular_values=frozen(s), rank=rank,
        null_space=frozen(null_rel), null_space_absolute=frozen(null_abs), rtol=float(rtol),
        method=used, notes=notes)


def two_mass_identifiability(model, parameterisation: str = "theta", *,
                             rtol: float = DEFAULT_RTOL) -> IdentifiabilityResult:
    """Identifiability of a two-mass joint from the motor angle, with an interpretation.

    Parameters
    ----------
    model : TwoMassJoint
        The point examined (its theta; for 'physical', its physical parameters).
    parameterisation : {'theta', 'physical'}
        The free seven-theta form (4.5) or the six physical parameters (4.3).

    Returns
    -------
    IdentifiabilityResult
        For 'theta': rank 6 and one null direction; its notes tell how the two
        sides of the consistency relation th6/th2 = th7/th1 move along it.

    References
    ----------
    Henriksson 2000, eqs. (4.3)-(4.6).
    """
    if parameterisation == "theta":
        th = np.array(model.theta, dtype=float)
        res = structural_identifiability(theta_parameterisation, th, names=THETA_NAMES, rtol=rtol)
        notes = []
        for v in res.null_space:          # relative coordinates: d ln|th_j| = v_j
            damping = v[5] - v[1]         # d ln(th6/th2)
            stiffness = v[6] - v[0]       # d ln(th7/th1)
            moved = ", ".join(f"{nm} {x:+.3f}" for nm, x in zip(THETA_NAMES, v) if abs(x) > 1e-3)
            notes.append(
                "Interpretation: the transfer function fixes th4, th7, th6 - th5 and a3, a2, a1 "
                "(4.6) -- six numbers for seven thetas. Along the null direction "
                f"({moved}) the damping side of the consistency relation, th6/th2, changes at "
                f"{damping:+.3f} per unit step (relative) while the stiffness side th7/th1 "
                f"changes at {stiffness:+.3f}: motor damping d trades against motor friction D1 "
                "(th2 + th3 fixed) and th5, th6 shift together, so the data cannot tell the "
                "physically consistent set (th6/th2 = th7/th1 = -J1/J2) from inconsistent ones. "
                "Imposing the relation -- the six physical parameters -- removes the direction.")
        return _with_notes(res, " ".join(notes))
    if parameterisation == "physical":
        p = model.physical()
        vals = np.array([getattr(p, nm) for nm in PHYSICAL_NAMES], dtype=float)
        res = structural_identifiability(physical_parameterisation, vals, names=PHYSICAL_NAMES,
                                         rtol=rtol)
        return _with_notes(res, "The six physical parameters map one-to-one onto the six "
                                "transfer-function coefficients here." if res.identifiable else "")
    raise _fail("parameterisation", parameterisation, "'theta' or 'physical'")


def _with_notes(res: IdentifiabilityResult, notes: str) -> IdentifiabilityResult:
    import dataclasses

    return dataclasses.replace(res, notes=notes)
