"""Bouncing orbits of the (5.9) loop by Newton's method on the return map at the exit surface."""

from __future__ import annotations

import json

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from forcekit import ParameterError
from forcekit.analysis import bouncing_orbits
from forcekit.analysis._bouncing import _ReturnMap

# the fixtures `model` (4.7) and `pi_loop` (5.9) are in tests/analysis/conftest.py


def _simulate(loop, k, z0, t_end):
    """The loop's own equations z' = M z + m + f k max(0, z_p - xc), by LSODA (not normalised)."""
    def f(_, z):
        return loop.M @ z + loop.m + loop.force_input * k * max(0.0, z[loop.position] - loop.surface)

    return solve_ivp(f, (0.0, t_end), z0, method="LSODA", rtol=1e-11, atol=1e-12, max_step=2e-4)


@pytest.fixture(scope="module")
def at_700(pi_loop):
    return bouncing_orbits(pi_loop, 700.0, candidates=100, newton_starts=5)


def test_a_stable_bouncing_orbit_at_700(pi_loop, at_700):
    assert at_700.stable, at_700.notes
    orbit = at_700.stable[0]
    assert orbit.verified and orbit.crossings == 2 and orbit.closure_error < 1e-6
    assert orbit.largest_multiplier < 1.0
    # independently: the loop's own equations from the orbit's exit state come back to it
    z0 = orbit.state(pi_loop)
    sol = _simulate(pi_loop, 700.0, z0, orbit.period)
    assert np.linalg.norm(sol.y[:, -1] - z0) < 1e-6 * np.linalg.norm(z0)
    pen = sol.y[pi_loop.position] - pi_loop.surface
    assert pen.min() < 0 < pen.max()                      # it leaves the contact and comes back
    json.dumps(at_700.to_dict(), allow_nan=False)


def test_a_saddle_orbit_at_700_repels(pi_loop, at_700):
    assert len(at_700.unstable) == 1, at_700.orbits
    saddle = at_700.unstable[0]
    assert saddle.verified and saddle.largest_multiplier > 1.0
    assert sum(abs(m) > 1 for m in saddle.multipliers) == 1
    # a start 1e-7 off it leaves it, growing like its multiplier per period
    z0 = saddle.state(pi_loop)
    z1 = z0 * (1 + 1e-7)
    sol = _simulate(pi_loop, 700.0, z1, 15 * saddle.period)
    far = np.linalg.norm(sol.y - z0[:, None], axis=0).max()
    assert far > 1e3 * np.linalg.norm(z1 - z0)


def test_the_pair_meets_at_a_fold_near_661(pi_loop, at_700):
    """Continued from k = 700, the stable orbit and the saddle both exist at 661 (the saddle's
    multiplier nearer 1) and neither at 660: the saddle-node where the pair is born."""
    guesses = [o.exit_state for o in at_700.orbits]
    near = bouncing_orbits(pi_loop, 661.0, candidates=0, guesses=guesses)
    assert len(near.stable) == 1 and len(near.unstable) == 1
    assert 1.0 < near.unstable[0].largest_multiplier < at_700.unstable[0].largest_multiplier
    below = bouncing_orbits(pi_loop, 660.0, candidates=0, guesses=[o.exit_state for o in near.orbits])
    assert below.orbits == () and below.newton_starts == 2


@pytest.mark.slow
def test_no_bouncing_orbit_is_found_at_500(pi_loop):
    found = bouncing_orbits(pi_loop, 500.0, candidates=1000, newton_starts=20, bounces=(1, 2))
    assert found.orbits == ()
    assert found.returned > 100                           # the search was not vacuous


@pytest.mark.parametrize("c", [0.0, 0.3])
def test_the_return_maps_derivative_is_exact(pi_loop, c):
    """Projection and saltation (c > 0 makes the field jump at the surface) against differences."""
    rmap = _ReturnMap(pi_loop, 700.0, c, 5e-4, 2.0)
    x0 = np.array([-0.11164879, 9.49843881, -1.0, -208.85844510, -19.93362736])
    x0 = rmap.surface_point(x0[rmap.keep])[0]
    _, _, DP = rmap.derivative(x0)
    keep = rmap.keep
    J = rmap.reduced(DP)
    FD = np.zeros_like(J)
    for j in range(keep.size):
        e = np.zeros(keep.size)
        e[j] = 1e-6 * max(1.0, abs(x0[keep][j]))
        a, _, ok_a = rmap(rmap.surface_point(x0[keep] + e))
        b, _, ok_b = rmap(rmap.surface_point(x0[keep] - e))
        assert ok_a[0] and ok_b[0]
        FD[:, j] = (a[0, keep] - b[0, keep]) / (2 * e[j])
    assert np.allclose(J, FD, rtol=1e-5, atol=1e-6 * np.abs(FD).max())


def test_bad_arguments_name_the_value(pi_loop):
    import dataclasses

    for kw, text in [({"candidates": -1}, "candidates = -1"), ({"bounces": (0,)}, "bounces"),
                     ({"dt": 3.0}, "dt = 3.0"), ({"guesses": [[1.0, 2.0]]}, "guesses"),
                     ({"max_phase": 0.0}, "max_phase")]:
        with pytest.raises(ParameterError, match=text.replace("(", r"\(")):
            bouncing_orbits(pi_loop, 700.0, **kw)
    with pytest.raises(ParameterError, match="ContactLoop"):
        bouncing_orbits("loop", 700.0)
    sampled = dataclasses.replace(pi_loop, sampling_period=0.005)
    with pytest.raises(ParameterError, match="continuous loop"):
        bouncing_orbits(sampled, 700.0)
