"""Friction levels identified from simulated runs: a torque ramp (Fig 7.3) and constant-velocity runs."""

import numpy as np
import pytest

from forcekit._core.errors import NotFittedError, ParameterError
from forcekit.identification import ConstantVelocityFriction, IODataset, TorqueRampFriction
from forcekit.models import JointFriction
from forcekit.studies._chapter7 import (FRICTION_SENSOR, _dataset, _joint, constant_velocity_runs,
                                        model_viscous, torque_ramp_run)

CASES = {
    "fig7.3": (JointFriction(coulomb=0.1, static=0.3, viscous=0.005), 0.4),
    "other": (JointFriction(coulomb=0.15, static=0.45, viscous=0.01), 0.6),
}


@pytest.fixture(scope="module")
def joint():
    return _joint()


@pytest.mark.parametrize("case", CASES)
def test_ramp_levels_within_5_percent(joint, case):
    friction, peak = CASES[case]
    ramp = torque_ramp_run(friction, FRICTION_SENSOR, peak=peak, model=joint)
    est = TorqueRampFriction().fit(_dataset(ramp))
    L = est.levels_
    assert L.breakaway == pytest.approx(friction.static, rel=0.05)
    assert L.coulomb == pytest.approx(friction.coulomb, rel=0.05)
    assert L.viscous == pytest.approx(model_viscous(joint) + friction.viscous, rel=0.05)
    # the reading of Fig 7.3 is below Fc (the joint coasts), where the lag behind the ramp puts it
    assert L.stick < L.coulomb
    assert L.stick == pytest.approx(L.stick_predicted, rel=0.05)
    assert L.direction == 1.0 and L.start_time < L.stop_time
    assert est.score(_dataset(ramp)) > 80


@pytest.mark.parametrize("case", CASES)
def test_constant_velocity_levels_within_5_percent(joint, case):
    friction, _ = CASES[case]
    runs = [_dataset(r) for r in constant_velocity_runs(friction, FRICTION_SENSOR, speeds=(5.0, 20.0, -5.0, -20.0),
                                                        duration=2.0, model=joint)]
    est = ConstantVelocityFriction().fit(runs)
    L, viscous = est.levels_, model_viscous(joint) + friction.viscous
    for fc, fv in ((L.coulomb_pos, L.viscous_pos), (L.coulomb_neg, L.viscous_neg)):
        assert fc == pytest.approx(friction.coulomb, rel=0.05)
        assert fv == pytest.approx(viscous, rel=0.05)
    assert est.score(runs) > 99
    assert L.torque(-10.0) == pytest.approx(-L.coulomb_neg - 10 * L.viscous_neg)


def test_one_direction_and_bad_input(joint):
    friction, _ = CASES["fig7.3"]
    runs = [_dataset(r) for r in constant_velocity_runs(friction, FRICTION_SENSOR, speeds=(5.0, 15.0),
                                                        duration=2.0, model=joint)]
    L = ConstantVelocityFriction().fit(runs).levels_
    assert np.isnan(L.coulomb_neg) and L.coulomb == pytest.approx(L.coulomb_pos)
    with pytest.raises(ParameterError, match="at least 2"):
        ConstantVelocityFriction().fit(runs[:1])
    with pytest.raises(ParameterError, match="settle"):
        ConstantVelocityFriction(settle=-1.0)
    with pytest.raises(NotFittedError):
        TorqueRampFriction().score(runs[0])
    still = IODataset.from_arrays(np.linspace(0, 0.1, 200), np.zeros(200), 0.005)
    with pytest.raises(ParameterError, match="never leaves"):
        TorqueRampFriction().fit(still)
    with pytest.raises(ParameterError, match="still moving"):
        TorqueRampFriction().fit(IODataset.from_arrays(np.ones(200), np.r_[0.0, np.arange(199.0)], 0.005))
    with pytest.raises(ParameterError, match="smoothing"):
        TorqueRampFriction(smoothing=20)
