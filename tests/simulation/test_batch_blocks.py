"""The batch engine's blocked fast path gives the general loop's numbers, bit for bit."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.linalg import expm

from forcekit.control import ComplianceController, ImpedanceController
from forcekit.simulation import _batch, _blocks, simulate_batch
from forcekit.simulation._hybrid import propagate
from forcekit.simulation._plan import augmented, mode_matrices
from forcekit.simulation._series import SERIES_TERMS, series_at, series_propagate, series_terms

PI = ImpedanceController(K=5.0, D=1.0, Kc=0.02, Ti=2.0, torque_limit=0.6)
FIELDS = ("final_state", "final_force", "max_force", "switches", "status", "t_end")


def _general(monkeypatch, *args, **kwargs):
    """The same sweep through the general loop: no blocks, every row's parameters packed."""
    with monkeypatch.context() as m:
        m.setattr(_batch, "_block_columns", lambda *a: None)
        m.setattr(_batch, "_direct_columns", lambda *a: None)
        return simulate_batch(*args, **kwargs)


def _assert_same(a, b):
    for name in FIELDS:
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)


@pytest.fixture()
def calls(monkeypatch):
    """How often the blocked engine ran."""
    seen = []
    real = _blocks.run_blocks
    monkeypatch.setattr(_blocks, "run_blocks", lambda *a: (seen.append(1), real(*a))[1])
    return seen


def test_blocks_equal_the_general_loop(preset, screen, monkeypatch, calls):
    # 2 full blocks and a partial one; gains that reach the surface, stay off it, and diverge
    # (Kc = 100 without a torque limit); three contacts (per-row step matrices), several surfaces
    n = 2 * _blocks.BLOCK + 7
    rng = np.random.default_rng(14)
    wild = np.arange(n) % 11 == 3
    params = {"K": rng.uniform(0.5, 10.0, n), "D": rng.uniform(0.2, 3.0, n),
              "Kc": np.where(wild, 100.0, 0.02), "torque_limit": np.where(wild, 1e9, 0.6),
              "k": np.array([2.0, 5.0, 50.0])[np.arange(n) % 3], "xc": rng.uniform(6.0, 9.0, n)}
    kwargs = dict(params=params, duration=1.0, reference=10.0, contact=screen)
    fast = simulate_batch(preset, PI, **kwargs)
    assert calls == [1]
    slow = _general(monkeypatch, preset, PI, **kwargs)
    assert calls == [1]
    _assert_same(fast, slow)
    assert fast.switches.sum() > n // 2 and 0 < np.sum(fast.status == 1) < n   # events and failures


def test_one_contact_and_a_loop_torque_limit(preset, screen, monkeypatch, calls):
    kwargs = dict(params={"K": np.linspace(0.5, 10.0, 40)}, duration=1.0, reference=10.0,
                  contact=screen, surface=7.0, torque_limit=0.3)
    fast = simulate_batch(preset, PI, **kwargs)
    assert calls == [1]
    _assert_same(fast, _general(monkeypatch, preset, PI, **kwargs))


@pytest.mark.parametrize("case", ["compliance", "prefilter", "record"])
def test_other_sweeps_take_the_general_loop(preset, screen, calls, case):
    law = {"compliance": ComplianceController(K=2.0, D=0.1),
           "prefilter": ImpedanceController(K=5.0, D=1.0, prefilter_time_constant=0.05)}.get(case, PI)
    b = simulate_batch(preset, law, params={"K": [1.0, 3.0]}, duration=0.5, reference=10.0,
                       contact=screen, surface=7.0, record=case == "record")
    assert calls == [] and np.all(b.ok)


def test_series_propagation_is_the_exact_solution(preset):
    A, B, Bl = (np.asarray(a) for a in (preset.A, preset.B, preset.B_load))
    Am, E = mode_matrices(A, B, Bl, 50.0, 0.5, 0.006)
    rng = np.random.default_rng(2000)
    out, terms = np.empty(4), np.empty((SERIES_TERMS + 1, 4))
    for M in augmented(Am, E):
        for tau in (1e-9, 1e-4, 2.5e-3, 5e-3):
            x, w = rng.normal(size=4) * [7.0, 1.0, 7.0, 1.0], rng.normal(size=3) * [0.5, 50.0, 1.0]
            ref = (expm(M * tau) @ np.r_[x, w])[:4]
            assert series_propagate(M, x, w, tau, out)
            np.testing.assert_allclose(out, ref, rtol=0, atol=1e-13 * np.abs(ref).max())
            # the same series as terms for every fraction s of tau (the root finder's iterates)
            n_terms = series_terms(M, x, w, tau, terms)
            assert 0 < n_terms <= SERIES_TERMS + 1
            for s in (0.0, 0.3, 1.0):
                ref = (expm(M * s * tau) @ np.r_[x, w])[:4]
                series_at(terms, n_terms, s, out)
                np.testing.assert_allclose(out, ref, rtol=0, atol=1e-13 * np.abs(ref).max())
        # a step far longer than the plant's time scales: no convergence, the matrix exponential
        assert not series_propagate(M, x, w, 10.0, out)
        assert series_terms(M, x, w, 10.0, terms) == 0
        propagate(M, x, w, 10.0, out)
        ref = (expm(M * 10.0) @ np.r_[x, w])[:4]
        np.testing.assert_allclose(out, ref, rtol=1e-9, atol=1e-9 * np.abs(ref).max())


def test_direct_parameter_columns_equal_packing_every_row():
    K, Ti = np.linspace(0.5, 10.0, 30), np.linspace(0.5, 4.0, 30)
    direct = _batch._direct_columns(PI, {"K": K, "D": K[::-1] / 3}, 30)
    packed = np.array([ImpedanceController(K=k, D=k2 / 3, Kc=0.02, Ti=2.0, torque_limit=0.6).parameters()
                       for k, k2 in zip(K, K[::-1])])
    np.testing.assert_array_equal(direct, packed)
    assert _batch._direct_columns(PI, {"Ti": Ti}, 30) is None      # 1/Ti and Ts/Ti: packed per row
