"""Shared checks of the multibody tests."""

import numpy as np
import pytest


def _jacobian_matches_finite_differences(kin, q, h=1e-6):
    """Check ``kin``'s Jacobian at ``q`` against central differences of the tool position
    (rows 0-2) and forward differences of its rotation (rows 3-5); returns the Jacobian."""
    q = np.asarray(q, dtype=float)
    J = kin.update(q).jacobian.copy()
    R0 = kin.rotation.copy()
    for j in range(q.shape[0]):
        dq = np.zeros(q.shape[0])
        dq[j] = h
        p_plus = kin.update(q + dq).position.copy()
        R_plus = kin.rotation.copy()
        p_minus = kin.update(q - dq).position.copy()
        assert np.allclose((p_plus - p_minus) / (2 * h), J[:3, j], atol=1e-7)
        W = (R_plus - R0) @ R0.T / h               # skew(omega) to first order
        assert np.allclose([W[2, 1], W[0, 2], W[1, 0]], J[3:, j], atol=1e-5)
    return J


@pytest.fixture(scope="session")
def jacobian_matches_finite_differences():
    """``jacobian_matches_finite_differences(kin, q)``: the Jacobian checked by finite differences."""
    return _jacobian_matches_finite_differences
