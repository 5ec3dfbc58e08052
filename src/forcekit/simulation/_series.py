"""The exact solution of the held-input plant at a fraction of a step, by its Taylor series.

Where a switch is located inside a step, the state is needed at arbitrary
fractions ``tau`` of it: ``x(tau) = [I 0] exp(M tau) [x; w]`` for the augmented
generator ``M = [[A, E], [0, 0]]`` (Van Loan).  Only that one vector is
needed, not the matrix: summing ``sum_k (M tau)^k z / k!`` costs one small
matrix-vector product per term (the input rows of ``M`` are zero, so the input
part of every term after the first is zero), about 20-30 terms at the step
lengths of the simulator, against the ~20 matrix products of a scaled and
squared matrix exponential.

The series is summed until two successive terms are below ``2**-55`` of the
largest magnitude each state component has reached (the tail of an entire
series then lies below rounding); when that takes more than
:data:`SERIES_TERMS` terms (a step long against the plant's time scales, where
the terms would grow large and cancel), it reports failure and the caller
uses the matrix exponential instead.  A power-of-two (diagonal) scaling of the
states changes no rounding here, so badly scaled units (a stiffness of 1e4
beside a position of 1) do not hurt: what bounds the rounding is the growth
``exp(||D^-1 M D|| tau)`` of the best-balanced form, a factor ~14 at the fig 5.4
step.

References
----------
Moler & Van Loan, "Nineteen dubious ways to compute the exponential of a
matrix, twenty-five years later", SIAM Review 45(1), 2003, sec. 3 (Taylor
series) and 4 (the vector case).
"""

from __future__ import annotations

import numpy as np
from numba import njit

__all__ = ["SERIES_TERMS", "series_propagate", "series_terms", "series_at"]

#: Most terms of the series before it is declared unsuitable (the matrix exponential is used).
SERIES_TERMS = 60
#: A term is negligible below this fraction of its component's largest magnitude.
_NEGLIGIBLE = 2.0**-55


@njit(cache=True, nogil=True)
def series_propagate(M, x, w, tau, out):
    """out = x(tau) from x under the held inputs w; False (out unspecified) if it does not converge.

    ``M`` is the augmented generator (n+r, n+r) whose last r rows are zero.
    """
    n = x.shape[0]
    r = w.shape[0]
    d = np.empty(n)
    e = np.empty(n)
    peak = np.empty(n)
    # the first-order term (M z) tau, the only one the inputs enter
    for i in range(n):
        acc = 0.0
        for j in range(n):
            acc += M[i, j] * x[j]
        for j in range(r):
            acc += M[i, n + j] * w[j]
        d[i] = acc * tau
        out[i] = x[i] + d[i]
        peak[i] = max(abs(x[i]), abs(d[i]))
    quiet = 0
    for k in range(2, SERIES_TERMS + 1):
        scale = tau / k
        small = True
        for i in range(n):
            acc = 0.0
            for j in range(n):
                acc += M[i, j] * d[j]
            e[i] = acc * scale
        for i in range(n):
            d[i] = e[i]
            out[i] += d[i]
            a = abs(d[i])
            if a > peak[i]:
                peak[i] = a
            if a > _NEGLIGIBLE * peak[i]:
                small = False
        quiet = quiet + 1 if small else 0
        if quiet >= 2:
            return True
    return False


@njit(cache=True, nogil=True)
def series_terms(M, x, w, tau, C):
    """The series' terms ``C[k] = (M tau)^k [x; w] / k!`` (state part) for ``x(s tau)``, s in [0, 1].

    Returns the number of terms kept (C's first rows), or 0 when the series does not
    converge in :data:`SERIES_TERMS` terms (the caller propagates otherwise).  The same
    convergence rule as :func:`series_propagate`, at s = 1, bounds every s <= 1.
    ``C`` is (SERIES_TERMS + 1, n).
    """
    n = x.shape[0]
    r = w.shape[0]
    peak = np.empty(n)
    for i in range(n):
        acc = 0.0
        for j in range(n):
            acc += M[i, j] * x[j]
        for j in range(r):
            acc += M[i, n + j] * w[j]
        C[0, i] = x[i]
        C[1, i] = acc * tau
        peak[i] = max(abs(x[i]), abs(C[1, i]))
    quiet = 0
    for k in range(2, SERIES_TERMS + 1):
        scale = tau / k
        small = True
        for i in range(n):
            acc = 0.0
            for j in range(n):
                acc += M[i, j] * C[k - 1, j]
            C[k, i] = acc * scale
            a = abs(C[k, i])
            if a > peak[i]:
                peak[i] = a
            if a > _NEGLIGIBLE * peak[i]:
                small = False
        quiet = quiet + 1 if small else 0
        if quiet >= 2:
            return k + 1
    return 0


@njit(cache=True, nogil=True)
def series_at(C, n_terms, s, out):
    """out = x(s tau) from the terms of :func:`series_terms` (Horner in s)."""
    for i in range(out.shape[0]):
        acc = C[n_terms - 1, i]
        for k in range(n_terms - 2, -1, -1):
            acc = acc * s + C[k, i]
        out[i] = acc
