"""Robust certificates on partitions refined by given planes, and the cover path's soundness."""

from __future__ import annotations

import json

import numpy as np
import pytest

from forcekit import ParameterError
from forcekit.analysis import certify_robust, contact_hurwitz_limit, recession_feasible, recession_system

# the fixtures `model` (4.7), `pi_loop` (5.9) and `random_contact_loop` are in tests/analysis/conftest.py


def _plane(n, j, offset=0.0):
    h = np.zeros(n + 1)
    h[j], h[n] = 1.0, offset
    return h


def _left_modal_plane(A, lo, hi):
    """The plane w^T xi = 0, w the real part of A's left eigenvector with imaginary part in (lo, hi)."""
    w, VL = np.linalg.eig(A.T)
    i = next(i for i in range(len(w)) if lo < w[i].imag < hi)
    v = VL[:, i].real
    return np.append(v / np.linalg.norm(v), 0.0)


def test_given_planes_cut_every_corner_alike(pi_loop):
    h = _plane(pi_loop.n, pi_loop.velocity)               # the sign of the arm's velocity
    cert = certify_robust(pi_loop, (1.0, 40.0), refine=0, planes=[h])
    assert cert.certified, cert.reason
    assert len(cert.planes) == 1 and np.array_equal(cert.planes[0], h)
    for (k, c), s in zip(cert.vertices, cert.systems):
        ref = pi_loop.normalized(k, c).split(h)
        assert len(s.cells) == len(ref.cells) == 4
        for a, b in zip(s.cells, ref.cells):
            assert np.array_equal(a.A, b.A) and np.array_equal(a.G, b.G) and np.array_equal(a.g, b.g)
    ver = cert.verification
    assert ver.passed and all(v.passed for v in ver.corners)
    assert ver.interior and all(v.passed for _, _, v in ver.interior)
    doc = json.loads(json.dumps(cert.to_dict(), allow_nan=True))
    assert doc["planes"] == [h.tolist()]


@pytest.mark.parametrize("planes, text", [
    ([[1.0, 0.0]], "planes[0]"),
    ([np.zeros(6)], "h != 0"),
    ([[0, 0, 0, np.nan, 0, 0]], "finite"),
    (3.0, "planes = 3.0"),
])
def test_bad_planes_name_the_value(pi_loop, planes, text):
    with pytest.raises(ParameterError, match=text.replace("[", r"\[").replace("]", r"\]")):
        certify_robust(pi_loop, (1.0, 2.0), planes=planes)
    with pytest.raises(ParameterError, match=text.replace("[", r"\[").replace("]", r"\]")):
        recession_system(pi_loop, 10.0, planes=planes)


def test_planes_through_the_rest_point_mend_infinity_but_not_the_loop(pi_loop):
    """At k = 500 the two-cone LMIs at infinity are infeasible; two planes through the rest point
    (the sign of x5 and a modal coordinate of the contact matrix) make them feasible, and the
    loop's own LMIs on the same partition are still infeasible: the obstruction of the method at
    this stiffness is not (only) its part at infinity."""
    k = 500.0
    planes = [_plane(pi_loop.n, 4), _left_modal_plane(pi_loop.contact_matrix(k), 30.0, 100.0)]
    rec = recession_system(pi_loop, k, planes=planes)
    assert len(rec.cells) > 2 and all(np.allclose(c.a, 0.0) for c in rec.cells)
    assert recession_feasible(pi_loop, k, planes=planes) == "certified"   # two cones: infeasible
    # (test_robust: test_one_stiffness_fails_where_the_loop_at_infinity_fails)
    assert not certify_robust(pi_loop, (k, k), refine=0, planes=planes).certified


@pytest.mark.parametrize("cases", [pytest.param(4, id="4 cases"),
                                   pytest.param(30, id="30 cases", marks=pytest.mark.slow)])
def test_property_a_cover_never_certifies_past_the_hurwitz_limit(model, random_contact_loop, cases):
    """Random laws, intervals reaching past the contact cell's Hurwitz limit, covers by pieces
    (with and without given planes): zero certificates."""
    rng = np.random.default_rng(1313)
    tried = 0
    for case in range(cases):
        loop = random_contact_loop(rng, model)
        limit = contact_hurwitz_limit(loop, 0.5, k_upper=1e5)
        if not np.isfinite(limit):
            continue
        lo = float(limit * rng.uniform(0.05, 0.9))
        hi = float(limit * rng.uniform(1.0001, 1.5))
        planes = [_plane(loop.n, loop.velocity)] if rng.random() < 0.5 else []
        cert = certify_robust(loop, (lo, hi), refine=0, verify_samples=300, seed=case,
                              max_pieces=int(rng.integers(2, 6)), planes=planes)
        tried += 1
        assert not cert.certified, (case, lo, hi, limit)
        assert cert.status == "not certified" and "not Hurwitz" in cert.reason
        # every piece that was certified lies below the limit
        assert all(p.k_range[1] < limit for p in cert.pieces if p.certified)
    assert tried >= cases // 2            # the property is not vacuous
