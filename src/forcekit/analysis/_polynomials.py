"""Dense multivariate polynomials by exponent tables: the coefficient matching of SOS programs.

A polynomial in n variables of degree <= d is a coefficient vector over
:func:`exponents` ``(n, d)`` (graded, then lexicographic by variable).  The
maps below are sparse matrices acting on such vectors, so that a sum-of-squares
identity ``p = z^T Q z + s h`` becomes linear equations in the coefficients of
p, the entries of Q and those of the multiplier's Gram matrix.

References
----------
P. A. Parrilo, *Structured semidefinite programs and semialgebraic geometry
methods in robustness and optimization*, PhD thesis, Caltech 2000, ch. 4
(the Gram matrix form of a sum of squares).
"""

from __future__ import annotations

import itertools
from functools import lru_cache

import numpy as np
import scipy.sparse as sp

__all__ = ["exponents", "Monomials"]


@lru_cache(maxsize=64)
def exponents(n: int, degree: int, lowest: int = 0) -> tuple[tuple[int, ...], ...]:
    """Exponent tuples of the monomials in n variables of total degree lowest..degree."""
    out = []
    for d in range(lowest, degree + 1):
        for combo in itertools.combinations_with_replacement(range(n), d):
            e = [0] * n
            for i in combo:
                e[i] += 1
            out.append(tuple(e))
    return tuple(out)


def _add(a: tuple[int, ...], b: tuple[int, ...]) -> tuple[int, ...]:
    return tuple(x + y for x, y in zip(a, b))


class Monomials:
    """The monomials of degree <= ``degree`` in ``n`` variables, and linear maps on their coefficients."""

    def __init__(self, n: int, degree: int) -> None:
        self.n, self.degree = int(n), int(degree)
        self.mons = exponents(self.n, self.degree)
        self.index = {m: i for i, m in enumerate(self.mons)}
        self.table = np.array(self.mons, dtype=int).reshape(len(self.mons), self.n)

    def __len__(self) -> int:
        return len(self.mons)

    def vector(self, poly: dict) -> np.ndarray:
        """Coefficient vector of ``{exponent: coefficient}``."""
        out = np.zeros(len(self.mons))
        for mono, c in poly.items():
            out[self.index[tuple(mono)]] += c
        return out

    def gram_map(self, basis) -> sp.csr_matrix:
        """(N, m*m): row-major ``vec(Q)`` to the coefficients of ``z^T Q z``, z the monomials of basis."""
        m = len(basis)
        rows = [self.index[_add(a, b)] for a in basis for b in basis]
        return sp.csr_matrix((np.ones(m * m), (rows, np.arange(m * m))), shape=(len(self.mons), m * m))

    def product_map(self, poly: dict, basis) -> sp.csr_matrix:
        """(N, len(basis)): coefficients over ``basis`` of p to those of ``poly * p``."""
        rows, cols, vals = [], [], []
        for j, a in enumerate(basis):
            for b, c in poly.items():
                rows.append(self.index[_add(a, tuple(b))])
                cols.append(j)
                vals.append(float(c))
        return sp.csr_matrix((vals, (rows, cols)), shape=(len(self.mons), len(basis)))

    def lie_map(self, A: np.ndarray, a: np.ndarray) -> sp.csr_matrix:
        """(N, N): coefficients of V to those of ``grad V . (A y + a)`` (degree is kept)."""
        rows, cols, vals = [], [], []
        for j, al in enumerate(self.mons):
            for i in range(self.n):
                if al[i] == 0:
                    continue
                base = list(al)
                base[i] -= 1
                if a[i] != 0:
                    rows.append(self.index[tuple(base)]); cols.append(j); vals.append(al[i] * a[i])
                for k in np.flatnonzero(A[i]):
                    e = list(base)
                    e[k] += 1
                    rows.append(self.index[tuple(e)]); cols.append(j); vals.append(al[i] * A[i, k])
        return sp.csr_matrix((vals, (rows, cols)), shape=(len(self.mons), len(self.mons)))

    # --- evaluation, written apart from the maps above (the verification uses these) ---
    def values(self, coef: np.ndarray, Y: np.ndarray) -> np.ndarray:
        """p(y) at the rows of Y (N, n)."""
        return _powers(Y, self.table) @ coef

    def gradients(self, coef: np.ndarray, Y: np.ndarray) -> np.ndarray:
        """grad p(y) (N, n) at the rows of Y, from the exponent table."""
        out = np.empty((Y.shape[0], self.n))
        for i in range(self.n):
            t = self.table.copy()
            c = coef * t[:, i]
            t[:, i] = np.maximum(t[:, i] - 1, 0)
            out[:, i] = _powers(Y, t) @ c
        return out


def _powers(Y: np.ndarray, table: np.ndarray) -> np.ndarray:
    """(N, M) with entry y^alpha_j: products of integer powers by repeated multiplication (exact signs)."""
    top = int(table.max()) if table.size else 0
    pw = np.ones((Y.shape[0], Y.shape[1], top + 1))
    for k in range(1, top + 1):
        pw[:, :, k] = pw[:, :, k - 1] * Y
    out = np.ones((Y.shape[0], table.shape[0]))
    for i in range(table.shape[1]):
        out *= pw[:, i, table[:, i]]
    return out
