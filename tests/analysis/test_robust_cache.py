"""The memoised linear programs and batched scans behind robust certificates change no answer."""

from __future__ import annotations

import numpy as np
import pytest

from forcekit.analysis import _polyhedra as poly
from forcekit.analysis import _robust as robust
from forcekit.analysis import _sliding as sliding
from forcekit.analysis import certify_robust, impedance_contact_loop, switching_witness
from forcekit.models import irb2000_joint1

LAW = dict(Kc=0.02, xc=7, xr=10)
#: (controller, K, D, k_range, damping_range): certified and not certified boxes, with damping.
CASES = [("pi", 5, 1, (1, 10), (0, 0)), ("pi", 5, 1, (1, 500), (0, 0)), ("p", 20, 3, (1, 10), (0, 0)),
         ("pi", 5, 1, (1, 10), (0, 2))]


@pytest.fixture(scope="module")
def model():
    return irb2000_joint1()


def _loop(model, controller, K, D):
    kw = dict(Ti=2.0) if controller == "pi" else {}
    return impedance_contact_loop(model, controller=controller, K=K, D=D, **LAW, **kw)


def test_a_memoised_ball_equals_the_lp_and_is_a_copy():
    G = np.array([[1.0, 0.0], [0.0, 1.0], [-1.0, -1.0]])
    g = np.array([0.0, 0.0, 1.0])
    poly.interior_ball.cache_clear()
    first = poly.interior_ball(G, g)
    direct = poly.interior_ball.__wrapped__(G, g)
    assert first[0] == direct[0] and np.array_equal(first[1], direct[1]) and first[2] == direct[2]
    first[1][:] = 99.0                                   # the caller's copy, not the cache's
    again = poly.interior_ball(G, g)
    assert np.array_equal(again[1], direct[1])
    assert poly.interior_ball.cache_info().hits == 1
    # a different polyhedron (one bit of g changed) is solved, not looked up
    other = poly.interior_ball(G, np.nextafter(g, 2.0))
    assert poly.interior_ball.cache_info().misses == 2 and other[0] > 0


def test_a_second_gain_point_reuses_the_partitions_lps(model):
    certify_robust(_loop(model, "pi", 5, 1), (1, 10), refine=0)
    before = poly.interior_ball.cache_info().misses
    cert = certify_robust(_loop(model, "pi", 20, 3), (1, 10), refine=0)
    assert cert.certified
    assert poly.interior_ball.cache_info().misses == before   # same normalised partition


@pytest.mark.parametrize("case", CASES, ids=lambda c: f"{c[0]}-K{c[1]}-D{c[2]}-k{c[3]}-c{c[4]}")
def test_statuses_and_margins_equal_those_without_the_caches(model, case, monkeypatch):
    controller, K, D, k_range, c_range = case
    loop = _loop(model, controller, K, D)
    cached = certify_robust(loop, k_range, c_range, refine=0)
    monkeypatch.setattr(poly, "interior_ball", poly.interior_ball.__wrapped__)
    monkeypatch.setattr(sliding, "_sliding_lp", sliding._sliding_lp.__wrapped__)
    plain = certify_robust(loop, k_range, c_range, refine=0)
    assert cached.status == plain.status and cached.reason == plain.reason
    np.testing.assert_array_equal(cached.margin, plain.margin)
    for a, b in zip(cached.P, plain.P):
        np.testing.assert_array_equal(a, b)


def test_the_batched_hurwitz_scan_equals_matrix_by_matrix(model):
    loop = _loop(model, "pi", 5, 1)
    for k_range, c_range in (((1, 500), (0, 2)), ((1, 10), (0, 0))):
        worst, count, where = robust._hurwitz_scan(loop, k_range, c_range)
        ref = [(float(np.max(np.linalg.eigvals(loop.contact_matrix(k, c)).real)), (float(k), float(c)))
               for k in robust._grid(*k_range, robust.HURWITZ_GRID[0])
               for c in robust._grid(*c_range, robust.HURWITZ_GRID[1])]
        best = max(ref, key=lambda r: r[0])
        assert (worst, count, where) == (best[0], len(ref), best[1])


def test_the_batched_switching_search_equals_pair_by_pair(model):
    loop = _loop(model, "pi", 5, 1)
    vertices = loop.vertices((1, 500), (0, 0))
    witness = switching_witness(loop, vertices)
    assert witness is not None
    ts = robust.SWITCHING_DWELLS
    E1 = robust._transitions(loop.contact_matrix(*vertices[0]), ts)
    E2 = robust._transitions(loop.contact_matrix(*vertices[1]), ts)
    R = np.array([[np.max(np.abs(np.linalg.eigvals(e2 @ e1))) for e2 in E2] for e1 in E1])
    i, j = np.unravel_index(int(np.argmax(np.log(R) / (ts[:, None] + ts[None, :]))), R.shape)
    assert witness.dwell == (float(ts[i]), float(ts[j]))
