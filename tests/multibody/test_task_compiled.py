"""The task laws' compiled step against their Python step (the reference), law by law.

Each case records the measurements of a short closed-loop run of the reference on the
three-joint arm at the tilted board, then steps the compiled law and the reference from
the same state on the same measurements: the torques and the states agree to 1e-12 at
every step (on this machine they are bit-identical: the same BLAS and LAPACK calls).
"""

import dataclasses

import numpy as np
import pytest

from forcekit import ParameterError
from forcekit.control import WrenchProcessing
from forcekit.multibody import (
    Approach,
    CartesianImpedance,
    Circle,
    DirectForce,
    Hold,
    HybridForcePosition,
    MujocoArm,
    ParallelForcePosition,
    Sequence,
    Whiteboard,
    irb2000_arm,
    simulate_task,
)
from forcekit.multibody._task_law import default_wrench_processing

TS = 0.005


@pytest.fixture(scope="module")
def setup():
    arm = irb2000_arm(board=Whiteboard(tilt_deg=5.0))
    board = arm.board
    c, u, v, d = board.surface_point, board.axis_u, board.axis_v, board.push_direction
    first = c + 0.05 * u
    q0 = arm.kinematics().solve_position(first - 0.002 * d, np.asarray(arm.home, dtype=float))
    approach = Approach(first - 0.002 * d, first, 0.04)
    circle = Circle(c, 0.05, u, v, period_s=0.6, start_s=0.06, ramp_s=0.05)
    return arm, q0, {"sequence": Sequence((approach, circle), (0.04,)), "circle": circle,
                     "hold": Hold(first + 0.001 * d), "approach": approach, "none": None,
                     "given": _Given(first + 0.001 * d)}


class _Given:
    """A trajectory of the user's own (no compiled form): evaluated in Python, the rest compiled."""

    def __init__(self, point):
        self.point = np.asarray(point, dtype=float)

    def position(self, t):
        return self.point + 0.01 * np.array([np.sin(3 * t), 0.0, 0.0])

    def velocity(self, t):
        return 0.03 * np.array([np.cos(3 * t), 0.0, 0.0])


class _Recorder:
    def __init__(self, law):
        self.law, self.measurements = law, []

    def __getattr__(self, name):
        return getattr(self.law, name)

    def step(self, state, m):
        self.measurements.append(np.array(m))
        return self.law.step(state, m)


def _wrench(arm, **kw):
    nominal = default_wrench_processing(arm, TS)
    return WrenchProcessing(tool_mass_kg=nominal.tool_mass_kg, tool_cog_m=nominal.tool_cog_m,
                            tool_offset_m=nominal.tool_offset_m, Ts=TS, **kw)


CASES = {
    "hybrid-observer-sequence": (HybridForcePosition, "sequence", {}),
    "hybrid-derivative-decoupled-lowpass-tare": (
        HybridForcePosition, "circle", {"velocity": "derivative", "inertia_decoupling": True,
                                        "wrench": ("lowpass", {"lowpass_hz": 40.0, "tare": True})}),
    "direct-true-circle": (DirectForce, "circle", {"velocity": "true"}),
    "direct-observer-approach-no-integral": (DirectForce, "approach", {"Ti_s": float("inf")}),
    "parallel-observer-hold-no-coriolis": (
        ParallelForcePosition, "hold", {"coriolis_compensation": False, "acceleration_feedforward": False}),
    "parallel-observer-given-decoupled": (ParallelForcePosition, "given", {"inertia_decoupling": True}),
    "impedance-force-feedback-integral": (
        CartesianImpedance, "none", {"force_gain": 0.5, "Ti_s": 0.02, "integral_limit_N": 0.3}),
    "impedance-gravity-only-given": (
        CartesianImpedance, "given", {"coriolis_compensation": False, "damping_compensation": False,
                                      "wrench": ("bias", {"bias": (0.1, -0.2, 0.05, 0.0, 0.01, 0.0)})}),
}


def _law(setup, case):
    arm, q0, trajectories = setup
    cls, trajectory, options = CASES[case]
    options = dict(options)
    if "wrench" in options:
        options["wrench"] = _wrench(arm, **options["wrench"][1])
    return cls(arm, trajectory=trajectories[trajectory], Ts=TS, **options), q0


def _recorded(arm, law, q0, duration=0.15):
    rec = _Recorder(dataclasses.replace(law, compiled=False))
    simulate_task(arm, rec, duration=duration, q0=q0)
    return rec.measurements


def _assert_same_steps(law, reference, measurements, p=None):
    n = law.n_joints
    s_ref = reference.initial_state(measurements[0][1:1 + n].copy())
    s_fast = s_ref.copy()
    for k, m in enumerate(measurements):
        tau_ref = (reference.step(s_ref, m) if p is None else reference.step_packed(p, s_ref, m))
        tau = law.step(s_fast, m) if p is None else law.step_packed(p, s_fast, m)
        scale = max(1.0, float(np.abs(tau_ref).max()))
        np.testing.assert_allclose(tau, tau_ref, rtol=0, atol=1e-12 * scale, err_msg=f"step {k}")
        np.testing.assert_allclose(s_fast, s_ref, rtol=1e-12, atol=1e-12, err_msg=f"step {k}")


@pytest.mark.parametrize("case", list(CASES))
def test_the_compiled_step_gives_the_reference_torques(setup, case):
    arm = setup[0]
    law, q0 = _law(setup, case)
    assert law._compiled_step is not None                  # the case is one the kernels cover
    measurements = _recorded(arm, law, q0)
    assert max(float(np.abs(m[law.layout.wrench_slice]).max()) for m in measurements) > 0.5
    _assert_same_steps(law, dataclasses.replace(law, compiled=False), measurements)


def test_retuned_laws_share_the_packing_and_keep_the_reference_torques(setup):
    arm = setup[0]
    law, q0 = _law(setup, "hybrid-observer-sequence")
    measurements = _recorded(arm, law, q0, duration=0.08)
    law.step(law.initial_state(measurements[0][1:4].copy()), measurements[0])
    retuned = law.with_parameters(K=0.5, D=2.0, F_ref=3.0)
    assert retuned._compiled_step is law._compiled_step
    reference = dataclasses.replace(law, compiled=False).with_parameters(K=0.5, D=2.0, F_ref=3.0)
    _assert_same_steps(retuned, reference, measurements)
    _assert_same_steps(law, dataclasses.replace(law, compiled=False), measurements,
                       p=np.array([0.7, 1.3, 4.0]))


def test_near_a_singularity_the_law_steps_in_python_with_the_damped_inverse(setup):
    arm, _, trajectories = setup
    law = HybridForcePosition(arm, trajectory=trajectories["hold"], Ts=TS, inertia_decoupling=True)
    reference = dataclasses.replace(law, compiled=False)
    m = np.zeros(law.layout.size)
    m[1:4] = (0.0, 1.9, 1.9)                   # s_min(J) = 4e-4, below 2 dls_damping
    m[1 + 7 * 3:] = (0.0, 0.0, 3.0, 0.0, 0.0, 0.0)
    s_ref = reference.initial_state(m[1:4].copy())
    s_fast = s_ref.copy()
    before = s_fast.copy()
    assert law._compiled_step.step(law.parameters(), s_fast, m) is None     # left to Python...
    np.testing.assert_array_equal(s_fast, before)                            # ...untouched
    tau = law.step(s_fast, m)
    np.testing.assert_array_equal(tau, reference.step(s_ref, m))
    np.testing.assert_array_equal(s_fast, s_ref)
    assert np.all(np.isfinite(tau))


def test_a_nan_measurement_gives_zero_torque_and_clipping_holds(setup):
    arm, q0, trajectories = setup
    law = DirectForce(arm, trajectory=trajectories["hold"], Ts=TS, K_N_per_m=1e7)
    reference = dataclasses.replace(law, compiled=False)
    m = np.zeros(law.layout.size)
    m[1:4] = q0
    s_ref, s_fast = reference.initial_state(q0), law.initial_state(q0)
    m[2] = np.nan
    np.testing.assert_array_equal(law.step(s_fast, m), np.zeros(3))
    np.testing.assert_array_equal(reference.step(s_ref, m), np.zeros(3))
    np.testing.assert_array_equal(s_fast, s_ref)  # the observer took the NaN in, as the reference
    s_ref, s_fast = reference.initial_state(q0), law.initial_state(q0)
    m[1:4] = q0 + 0.05                          # far from the hold point: the stiff law saturates
    tau = law.step(s_fast, m)
    np.testing.assert_array_equal(tau, reference.step(s_ref, m))
    assert np.any(np.abs(tau) == np.asarray(arm.torque_limits))


def test_compiled_is_a_flag(setup):
    with pytest.raises(ParameterError, match="compiled"):
        HybridForcePosition(setup[0], compiled="yes")


def test_the_backend_records_what_a_physics_step_loop_computes(setup):
    """MujocoArm steps a period in one call: the same state as one ``mj_step`` a physics step."""
    import mujoco

    arm, q0, _ = setup
    backend = MujocoArm(arm, q0=q0)
    backend.start(TS, 20)
    rng = np.random.default_rng(3)
    torques = rng.uniform(-5.0, 5.0, (20, 3)) + backend._kin.update(q0).gravity
    m = np.zeros(backend.layout.size)
    for tau in torques:
        backend.read(m)
        backend.write(tau)
    model = arm.model
    data = mujoco.MjData(model)
    data.qpos[backend._lq] = q0
    data.ctrl[backend._act] = np.clip(backend._kin.update(q0).gravity, -backend._limits, backend._limits)
    mujoco.mj_forward(model, data)
    for k, tau in enumerate(torques):
        data.ctrl[backend._act] = np.clip(tau, -backend._limits, backend._limits)
        for _ in range(round(TS / arm.physics_dt)):
            mujoco.mj_step(model, data)
        np.testing.assert_allclose(backend.q[k + 1], data.qpos[backend._lq], rtol=0, atol=1e-12)
        np.testing.assert_allclose(backend.true_velocity[k + 1], data.qvel[backend._lv], rtol=0, atol=1e-12)
    backend.read(m)
    np.testing.assert_array_equal(m[1:4], backend.q[-1])
    np.testing.assert_array_equal(m[1 + 3 * 3 + 1:1 + 7 * 3:4], backend.true_velocity[-1])
