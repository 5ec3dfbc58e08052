"""The compiled matrix exponential against SciPy's."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.linalg import expm

from forcekit._core.expm import expm_scaled
from forcekit.simulation._plan import augmented, mode_matrices


def test_thesis_plant_augmented_generator(preset):
    Am, E = mode_matrices(preset.A, preset.B, preset.B_load, 5.0, 0.3, 0.014)
    M = augmented(Am, E)
    for mode in (0, 1):
        for tau in (1e-7, 1e-4, 2.3e-3, 5e-3, 0.1):
            ref = expm(M[mode] * tau)
            np.testing.assert_allclose(expm_scaled(M[mode], tau), ref, rtol=1e-11, atol=1e-13 * np.abs(ref).max())


@settings(max_examples=50, deadline=None)
@given(st.integers(0, 2**32 - 1), st.floats(1e-6, 0.01))
def test_random_matrices(seed, tau):
    rng = np.random.default_rng(seed)
    M = rng.normal(size=(5, 5)) * 200
    ref = expm(M * tau)
    np.testing.assert_allclose(expm_scaled(M, tau), ref, rtol=1e-9, atol=1e-11 * np.abs(ref).max())
