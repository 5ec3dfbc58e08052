"""ArmKinematics against finite differences and MuJoCo's own dynamics; damped least squares."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from forcekit import ParameterError
from forcekit.multibody import ArmKinematics, damped_pinv, irb2000_arm


@pytest.fixture(scope="module")
def arm():
    return irb2000_arm()


def test_jacobian_matches_finite_differences(arm, jacobian_matches_finite_differences):
    kin = arm.kinematics()
    rng = np.random.default_rng(1)
    for q in [arm.home, *rng.uniform(-1, 1, (3, 3))]:
        jacobian_matches_finite_differences(kin, q)


def test_mass_matrix_and_bias_match_mujocos_forward(arm):
    kin = ArmKinematics(arm)
    m = arm.rigid().model
    d = mujoco.MjData(m)
    q, w = np.array([0.3, -0.4, 0.9]), np.array([0.5, -1.0, 2.0])
    d.qpos[:3], d.qvel[:3] = q, w
    mujoco.mj_forward(m, d)
    M = np.zeros((m.nv, m.nv))
    try:
        mujoco.mj_fullM(m, d, M)
    except TypeError:
        mujoco.mj_fullM(m, M, d.qM)
    kin.update(q, w)
    assert np.allclose(kin.mass_matrix, M, rtol=1e-12, atol=1e-12)
    assert np.allclose(kin.bias, d.qfrc_bias, rtol=1e-12, atol=1e-12)
    d.qvel[:] = 0
    mujoco.mj_forward(m, d)
    assert np.allclose(kin.gravity, d.qfrc_bias, atol=1e-12)
    assert not np.allclose(kin.bias, kin.gravity)        # the velocity terms are there
    with pytest.raises(ValueError):
        kin.jacobian[0, 0] = 1.0                         # read-only views
    with pytest.raises(ParameterError, match=r"\(3,\)"):
        kin.update([0.0, 0.0])


def test_damped_pinv_is_the_pseudo_inverse_away_from_singularities_and_finite_at_them():
    J = np.array([[1.0, 0.2, 0.0], [0.0, 1.0, 0.3]])
    assert np.allclose(damped_pinv(J), np.linalg.pinv(J), atol=1e-14)
    singular = np.array([[1.0, 1.0], [1.0, 1.0]])
    P = damped_pinv(singular, damping=0.05)
    assert np.all(np.isfinite(P)) and np.abs(P).max() < 1.0
    assert np.array_equal(damped_pinv(np.zeros((3, 2))), np.zeros((2, 3)))
    near = np.array([[1.0, 0.0], [0.0, 1e-9]])
    assert np.abs(damped_pinv(near)).max() < 1 / 0.05       # bounded by 1/(2*lambda)-ish
    with pytest.raises(ParameterError, match="finite"):
        damped_pinv(np.array([[np.nan]]))
