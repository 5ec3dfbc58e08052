"""The contact loop: affine in (k, c), equal to the thesis' PWA systems, normalised to a fixed partition."""

from __future__ import annotations

import numpy as np
import pytest

from forcekit.analysis import (ContactLoop, impedance_contact_loop, impedance_pwa, observer_contact_loop,
                               observer_impedance_pwa)
from forcekit.control import butterworth_observer, lqr_design
from forcekit import ParameterError


def _same(a, b, atol=1e-9):
    assert [c.label for c in a.cells] == [c.label for c in b.cells]
    for ca, cb in zip(a.cells, b.cells):
        np.testing.assert_allclose(ca.A, cb.A, atol=atol)
        np.testing.assert_allclose(ca.a, cb.a, atol=atol)
        np.testing.assert_allclose(ca.G, cb.G, atol=atol)
        np.testing.assert_allclose(ca.g, cb.g, atol=atol)


@pytest.mark.parametrize("controller, Ti", [("p", None), ("pi", 2.0)])
@pytest.mark.parametrize("xr", [10.0, 5.0])
def test_at_k_is_the_thesis_system_5_8_and_5_9(preset, controller, Ti, xr):
    loop = impedance_contact_loop(preset, controller=controller, Kc=0.02, K=5, D=1, xc=7, xr=xr, Ti=Ti)
    for k in (1.0, 50.0, 500.0):
        _same(loop.at(k), impedance_pwa(preset, controller=controller, Kc=0.02, K=5, D=1, k=k, xc=7,
                                        xr=xr, Ti=Ti), atol=1e-9 * k)


def test_observer_loop_at_k_is_the_loop_of_6_8(preset):
    fb = lqr_design(preset, K=15, D=1, R=1000)
    obs = butterworth_observer(preset, 110)
    loop = observer_contact_loop(preset, fb, obs, xc=-3.0, xr=0.0)
    _same(loop.at(5.0), observer_impedance_pwa(preset, fb, obs, k=5.0, xc=-3.0, xr=0.0), atol=1e-8)


def test_the_equilibrium_is_5_6_and_the_normalised_partition_is_fixed(preset):
    loop = impedance_contact_loop(preset, controller="p", Kc=0.02, K=5, D=1, xc=7, xr=10)
    for k in (1.0, 5.0, 500.0):
        z = loop.equilibrium(k)
        assert z[2] == pytest.approx((5 * 10 + k * 7) / (5 + k), rel=1e-12)  # (5.6)
        H = loop.normalized(k).hyperplanes
        np.testing.assert_allclose(H, [[0, 0, 1, 0, 1]], atol=1e-12)


def test_normalised_cells_are_affine_in_k_and_c(preset):
    loop = impedance_contact_loop(preset, controller="pi", Kc=0.02, K=5, D=1, xc=7, xr=10, Ti=2.0)
    lo, hi, mid = loop.normalized(2.0, 0.1), loop.normalized(8.0, 0.5), loop.normalized(5.0, 0.3)
    for cl, ch, cm in zip(lo.cells, hi.cells, mid.cells):
        np.testing.assert_allclose(cm.A, 0.5 * (cl.A + ch.A), atol=1e-9)
        np.testing.assert_allclose(cm.a, 0.5 * (cl.a + ch.a), atol=1e-9)


def test_a_rest_point_on_the_surface_cannot_be_normalised(preset):
    loop = impedance_contact_loop(preset, controller="p", Kc=0.02, K=5, D=1, xc=7, xr=7)
    with pytest.raises(ParameterError, match="on the surface"):
        loop.normalized(5.0)


def test_bad_boxes_and_sizes_are_refused(preset):
    loop = impedance_contact_loop(preset, controller="p", Kc=0.02, K=5, D=1, xc=7, xr=10)
    for box in ((0.0, 5.0), (5.0, 1.0), (1.0, float("inf")), "ab"):
        with pytest.raises(ParameterError, match="k_range"):
            loop.vertices(box)
    with pytest.raises(ParameterError, match="c_range"):
        loop.vertices((1.0, 2.0), (-1.0, 0.0))
    assert loop.vertices((1.0, 500.0), (0.0, 0.5)) == [(1.0, 0.0), (1.0, 0.5), (500.0, 0.0), (500.0, 0.5)]
    with pytest.raises(ParameterError, match="position"):
        ContactLoop(np.eye(2), [0, 0], [1, 0], position=2, velocity=1, surface=0.0)
