"""Matrix exponential inside compiled code (for event location within a sample).

Scaling and squaring with a Horner-evaluated Taylor polynomial of degree 14
after scaling to ``||M||_1 <= 1/2``: truncation below 1e-16 relative.  SciPy's
Pade-based ``expm`` computes the per-step matrices outside compiled code; this
routine is only needed at the arbitrary fractions of a step where a contact
switch is located, and is tested against SciPy.

References
----------
Moler & Van Loan, "Nineteen dubious ways to compute the exponential of a
matrix, twenty-five years later", SIAM Review 45(1), 2003, sec. 3 and 6.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

_DEGREE = 14


@njit(cache=True, nogil=True)
def _matmul_into(A, B, out):
    n = A.shape[0]
    for i in range(n):
        for j in range(n):
            acc = 0.0
            for k in range(n):
                acc += A[i, k] * B[k, j]
            out[i, j] = acc


@njit(cache=True, nogil=True)
def expm_scaled(M, tau):
    """expm(M * tau) for a small dense square matrix M (plain loops, three work arrays)."""
    n = M.shape[0]
    norm = 0.0
    for j in range(n):
        col = 0.0
        for i in range(n):
            col += abs(M[i, j])
        norm = max(norm, col)
    norm *= tau
    s = 0
    if norm > 0.5:
        s = int(math.ceil(math.log2(norm / 0.5)))
    X = M * (tau / 2.0**s)
    T = np.eye(n)
    W = np.empty((n, n))
    # Horner: T <- I + X T / k, k = degree .. 1
    for k in range(_DEGREE, 0, -1):
        _matmul_into(X, T, W)
        for i in range(n):
            for j in range(n):
                T[i, j] = W[i, j] / k
            T[i, i] += 1.0
    for _ in range(s):
        _matmul_into(T, T, W)
        T, W = W, T
    return T
