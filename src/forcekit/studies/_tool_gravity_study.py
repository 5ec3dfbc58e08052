"""Tool gravity compensation on the three-joint arm: identify the pen's load, then sweep the tool.

Registered as the scenario ``arm-tool-gravity`` (commands reproduce, simulate).
The IRB2000-like arm of :func:`~forcekit.multibody.irb2000_arm` (no board)
carries its pen on a six-axis F/T sensor whose reading also has a constant
bias.  A joint-space computed-torque PD on the controller's model copy
(``tau = bias(q, w) + M(q) (qdd_d + Kp e + Kd e_dot)``, 4 Hz, critically
damped) moves the arm between stops along minimum-jerk paths and holds it at
each; the sensor is read at every 2 ms period.

1. **Identification** (:class:`~forcekit.identification.ToolLoadEstimator`):
   the raw reading averaged over the end of the rest at a few static poses,
   with the sensor's orientation from the measured angles, gives the tool's
   mass, centre of gravity and the six biases by least squares (Kubus,
   Kroger & Wahl 2008), compared with the model's (the sensor body's subtree
   mass and centre of mass).
2. **Sweep**: every joint moves slowly through its range (joint 3 turns the
   pen through about 300 degrees about the joints' axis, joint 1 through
   120 degrees about the vertical), stopping at a number of poses; the
   identified :class:`~forcekit.control.WrenchProcessing` compensates the raw
   reading.  The issue's done-when -- the compensated wrench stays below
   0.05 N and 0.005 N m with a noise-free sensor -- is checked **at the rest
   stops** (the last part of each rest): while the arm moves, the tool's own
   inertial forces, which a static load model does not remove, are in the
   reading; their largest value along the moving parts is reported.
3. **Noise**: the same again with white noise on the sensor and a first-order
   low-pass in the processing; the compensated residual at rest is reported
   against the filtered noise floor ``sigma sqrt(a / (2 - a))``.
4. **Sign**: the pen pressed against the board; the processed sensor wrench
   equals MuJoCo's contact wrench (the wrench the tool exerts, base frame, at
   the tool site), so the sign and frame conventions agree.

References
----------
D. Kubus, T. Kroger, F. M. Wahl, "On-line estimation of inertial parameters
using a recursive total least-squares approach", IEEE/RSJ IROS 2008.
T. Flash, N. Hogan, "The coordination of arm movements", J. Neuroscience 5,
1985 (minimum-jerk paths).
Henriksson 2000, ch. 8 (future work: force control in more dimensions).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..control import WrenchProcessing
from ..identification import ToolLoadEstimator
from ..multibody import MujocoArm, Whiteboard, irb2000_arm
from ..runtime import WrenchSensorEffects
from ..studies import CheckResult, ScenarioOutcome
from ._figure_specs import FigureSpec

__all__ = ["ToolGravityStudy", "SweepRecord", "joint_program", "model_tool_load",
           "IDENTIFICATION_POSES", "SWEEP_RANGES_RAD"]

NAME = "arm-tool-gravity"
TS = 0.002                                  # s: the controller period
FORCE_LIMIT_N, TORQUE_LIMIT_NM = 0.05, 0.005   # the done-when
#: The static poses of the identification (rad): the pen tilted to five angles, in order.
IDENTIFICATION_POSES = ((0.2, 0.0, -2.0), (0.0, 0.2, -0.9), (0.4, -0.2, 0.3),
                        (-0.4, 0.4, 1.3), (-0.2, -0.3, 2.4))
#: Each joint's sweep (rad): joint 3 turns the pen through ~300 degrees.
SWEEP_RANGES_RAD = ((-1.05, 1.05), (-0.5, 0.5), (-2.6, 2.6))
#: The sensor's constant offset (N, N m) in every run.
SENSOR_BIAS = (0.4, -0.25, 0.6, 0.02, -0.015, 0.01)
#: The noisy run: white noise on the sensor, low-pass in the processing.
NOISE_N, NOISE_NM, LOWPASS_HZ, NOISE_SEED = 0.05, 0.005, 10.0, 7
_BANDWIDTH_HZ = 8.0
_SRC = "issue 11 done-when: tool gravity compensation, 0.05 N / 0.005 N m (noise-free sensor)"
_REASON = ("the thesis' joint has no wrist sensor: forcekit's own requirement for the arm "
           "(issue 11), on its MuJoCo model")


@dataclass(frozen=True, eq=False)
class SweepRecord:
    """What a joint program recorded at every period.

    Attributes
    ----------
    t : ndarray (N,)
        Time (s).
    q : ndarray (N, n)
        Measured joint angles (rad).
    raw : ndarray (N, 6)
        The sensor's reading (sensor frame, N and N m), as the law would read it.
    rotations : ndarray (N, 3, 3)
        The sensor's orientation (base <- sensor) from the measured angles.
    stop : ndarray (N,) of int
        The stop whose rest window (the end of its rest) the sample lies in; -1 elsewhere.
    moving : ndarray (N,) of bool
        True while the path moves (between stops).
    contact : ndarray (N, 6)
        The backend's true exerted wrench (base frame, tool site).
    normal_force : ndarray (N,)
        The pen-board contact force (N).
    """

    t: np.ndarray
    q: np.ndarray
    raw: np.ndarray
    rotations: np.ndarray
    stop: np.ndarray
    moving: np.ndarray
    contact: np.ndarray
    normal_force: np.ndarray

    def rest_means(self) -> tuple[np.ndarray, np.ndarray]:
        """Per stop, the mean raw reading over its rest window and the orientation there."""
        stops = np.unique(self.stop[self.stop >= 0])
        R = np.array([self.rotations[self.stop == s][-1] for s in stops])
        W = np.array([self.raw[self.stop == s].mean(axis=0) for s in stops])
        return R, W


def _min_jerk(tau: float) -> tuple[float, float, float]:
    """Minimum-jerk path s(tau), ds/dtau, d2s/dtau2 on [0, 1] (Flash and Hogan 1985)."""
    tau = min(max(tau, 0.0), 1.0)
    s = tau ** 3 * (10 - 15 * tau + 6 * tau ** 2)
    ds = 30 * tau ** 2 * (1 - tau) ** 2
    dds = 60 * tau * (1 - tau) * (1 - 2 * tau)
    return s, ds, dds


def joint_program(arm, stops: Sequence[Sequence[float]], *, move_s: float, rest_s: float,
                  window_s: float, sensor: dict | None = None, push: Callable | None = None,
                  hold: bool = True, Ts: float = TS) -> SweepRecord:
    """Hold ``stops[0]`` for ``rest_s``, then move to each next stop in ``move_s`` and rest there.

    Parameters
    ----------
    arm : Arm
        The arm (its MuJoCo model is the robot, ``arm.kinematics()`` the controller's copy).
    stops : sequence of (n,)
        Joint angles (rad).
    move_s, rest_s, window_s : float
        Duration of each move and each rest, and the end part of each rest that
        counts as "at rest" (s).
    sensor : dict, optional
        Keywords of :class:`~forcekit.runtime.WrenchSensorEffects` (noise, bias, ...).
    push : callable, optional
        ``push(kin, w) -> (n,)`` extra joint torques (N m) from the controller's model
        (updated at the measured angles) and the joint velocities, e.g. ``J^T f`` to press a board.
    hold : bool
        Track the path with the joint PD (else only the model's bias torques and ``push``).
    Ts : float
        The controller period (s).
    """
    stops = np.asarray(stops, dtype=float)
    n_stops = stops.shape[0]
    segment = move_s + rest_s
    duration = rest_s + (n_stops - 1) * segment
    n_cycles = int(round(duration / Ts))
    backend = MujocoArm(arm, q0=stops[0])
    if sensor is not None:
        backend = WrenchSensorEffects(backend, **sensor)
    kin = arm.kinematics()
    layout = backend.layout
    P, X, Wr = layout.position, layout.true_state, layout.wrench_slice
    omega = 2 * math.pi * _BANDWIDTH_HZ
    Kp, Kd = omega ** 2, 2 * omega
    m = np.full(layout.size, np.nan)
    N = n_cycles + 1
    out = {"t": np.arange(N) * Ts, "q": np.empty((N, stops.shape[1])), "raw": np.empty((N, 6)),
           "R": np.empty((N, 3, 3)), "stop": np.full(N, -1), "moving": np.zeros(N, bool)}
    backend.start(Ts, n_cycles)
    try:
        for k in range(N):
            backend.read(m)
            t = k * Ts
            # the path: index of the stop being approached or held, and where along the move
            i = 0 if t < rest_s else min(int((t - rest_s) // segment) + 1, n_stops - 1)
            into = t - rest_s - (i - 1) * segment if i > 0 else t
            if i > 0 and into < move_s:
                s, ds, dds = _min_jerk(into / move_s)
                delta = stops[i] - stops[i - 1]
                qd, wd, ad = stops[i - 1] + s * delta, ds * delta / move_s, dds * delta / move_s ** 2
                out["moving"][k] = True
            else:
                qd, wd, ad = stops[i], 0.0 * stops[i], 0.0 * stops[i]
                rest_end = rest_s if i == 0 else segment
                if into >= rest_end - window_s - 1e-12:
                    out["stop"][k] = i
            q = m[P].copy()
            w = m[X][3::4]                       # link velocities of [phi1, w1, phi2, w2]
            kin.update(q, w)
            out["q"][k], out["raw"][k], out["R"][k] = q, m[Wr], kin.sensor_rotation
            if k == n_cycles:
                break
            tau = kin.bias + (kin.mass_matrix @ (ad + Kp * (qd - q) + Kd * (wd - w)) if hold else 0.0)
            if push is not None:
                tau = tau + push(kin, w)
            backend.write(tau)
    finally:
        backend.stop()
    return SweepRecord(out["t"], out["q"], out["raw"], out["R"], out["stop"], out["moving"],
                       np.asarray(backend.contact_wrench)[:N], np.asarray(backend.normal_force)[:N])


def model_tool_load(arm) -> tuple[float, np.ndarray, np.ndarray]:
    """The model's load on the sensor: (mass kg, centre of gravity m, tool-site offset m).

    The subtree of the sensor site's body (its mass and centre of mass) and
    the tool site, in the sensor frame, from the MuJoCo model at ``qpos0``.
    """
    import mujoco

    model = arm.rigid().model
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    s = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, arm.sensor_site)
    t = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, arm.tool_site)
    body = model.site_bodyid[s]
    R = data.site_xmat[s].reshape(3, 3)
    cog = R.T @ (data.subtree_com[body] - data.site_xpos[s])
    return float(model.body_subtreemass[body]), cog, R.T @ (data.site_xpos[t] - data.site_xpos[s])


def _compensate(proc: WrenchProcessing, rec: SweepRecord) -> np.ndarray:
    state = proc.initial_state()
    return np.array([proc.process(state, w, R) for w, R in zip(rec.raw, rec.rotations)])


def sweep_stops(n_stops: int, ranges_rad=SWEEP_RANGES_RAD) -> np.ndarray:
    """``n_stops`` poses spread evenly through each joint's range, all joints together."""
    s = np.linspace(0.0, 1.0, n_stops)[:, None]
    lo, hi = np.array(ranges_rad, dtype=float).T
    return lo + s * (hi - lo)


class ToolGravityStudy:
    """Identify the pen's load from static poses, then sweep the tool and check the residual.

    Parameters
    ----------
    n_stops : int
        Rest stops of the sweep.
    move_s, rest_s, window_s : float
        Each move's and rest's duration and the end part of a rest evaluated (s).
    average_s : float
        At the identification's poses the rest is longer by this, and the raw
        reading is averaged over it (s).
    sweep_ranges_rad : sequence of (low, high)
        Each joint's range swept (rad).
    """

    name = NAME
    title = "Tool gravity compensation: the pen's load identified, the tool swept through its range"
    source = ("Kubus, Kroger & Wahl 2008 (static load identification); issue 11 done-when "
              "(0.05 N / 0.005 N m)")
    commands = ("reproduce", "simulate")
    run_count = 4

    def __init__(self, n_stops: int = 7, move_s: float = 1.2, rest_s: float = 0.5,
                 window_s: float = 0.1, average_s: float = 0.3,
                 sweep_ranges_rad=SWEEP_RANGES_RAD) -> None:
        self.n_stops, self.move_s, self.rest_s, self.window_s = n_stops, move_s, rest_s, window_s
        self.average_s, self.sweep_ranges_rad = average_s, sweep_ranges_rad

    def _identify_and_sweep(self, arm, sensor: dict, lowpass_hz: float | None) -> dict:
        program = dict(move_s=self.move_s, rest_s=self.rest_s, window_s=self.window_s, sensor=sensor)
        poses = joint_program(arm, IDENTIFICATION_POSES, move_s=self.move_s, sensor=sensor,
                              rest_s=self.rest_s + self.average_s, window_s=self.average_s)
        est = ToolLoadEstimator().fit(*poses.rest_means())
        _, _, offset = model_tool_load(arm)
        proc = est.processing(tool_offset_m=tuple(offset), lowpass_hz=lowpass_hz, Ts=TS)
        sweep = joint_program(arm, sweep_stops(self.n_stops, self.sweep_ranges_rad), **program)
        comp = _compensate(proc, sweep)
        rest = sweep.stop >= 0
        f, tau = np.linalg.norm(comp[:, :3], axis=1), np.linalg.norm(comp[:, 3:], axis=1)
        return {"estimator": est, "processing": proc, "sweep": sweep, "compensated": comp,
                "rest_force_N": float(f[rest].max()), "rest_torque_Nm": float(tau[rest].max()),
                "moving_force_N": float(f[sweep.moving].max()),
                "moving_torque_Nm": float(tau[sweep.moving].max()),
                "rest_rms": np.sqrt(np.mean(comp[rest] ** 2, axis=0))}

    def _press(self) -> tuple[SweepRecord, np.ndarray]:
        """The pen pressed against the default board: the processed sensor vs the contact wrench."""
        board = Whiteboard()
        arm = irb2000_arm(board=board)
        d = board.push_direction
        mass, cog, offset = model_tool_load(arm)
        home = np.asarray(arm.home)
        kin = arm.kinematics()
        kin.update(home)
        # 5 mm into the board from the home pose's tip (before the board's centre)
        target = kin.position + (board.depth(kin.position) * -1.0 + 0.005) * d

        def push(kin, w):                    # a damped task-space spring towards the target
            J = kin.jacobian[:3]
            return J.T @ (1500.0 * (target - kin.position) - 200.0 * (J @ w))

        rec = joint_program(arm, (home,), move_s=0.0, rest_s=1.0, window_s=0.3, push=push,
                            hold=False)
        proc = WrenchProcessing(tool_mass_kg=mass, tool_cog_m=tuple(cog), tool_offset_m=tuple(offset))
        return rec, _compensate(proc, rec)

    def run(self, progress: Callable[[int], Any] | None = None) -> ScenarioOutcome:
        arm = irb2000_arm(board=None)
        mass, cog, _ = model_tool_load(arm)
        bias = np.asarray(SENSOR_BIAS)
        clean = self._identify_and_sweep(arm, {"bias": SENSOR_BIAS}, None)
        if progress is not None:
            progress(2)
        noisy = self._identify_and_sweep(arm, {"bias": SENSOR_BIAS, "noise_N": NOISE_N,
                                               "noise_Nm": NOISE_NM, "seed": NOISE_SEED}, LOWPASS_HZ)
        if progress is not None:
            progress(1)
        est = clean["estimator"]
        checks = [
            CheckResult("identified tool mass", NAME, "|mass_ - model mass|",
                        abs(est.mass_ - mass), None, {"bound": 1e-4}, abs(est.mass_ - mass) <= 1e-4,
                        "Kubus, Kroger & Wahl 2008 (static rows)", "noise-free", unit="kg",
                        status="consistency", reason=f"the model's {mass:g} kg: {_REASON}"),
            CheckResult("identified centre of gravity", NAME, "|cog_ - model cog|",
                        float(np.linalg.norm(est.cog_ - cog)), None, {"bound": 1e-4},
                        bool(np.linalg.norm(est.cog_ - cog) <= 1e-4),
                        "Kubus, Kroger & Wahl 2008 (static rows)", "noise-free", unit="m",
                        status="consistency", reason=f"the model's {np.round(cog, 6).tolist()} m "
                        f"(sensor frame): {_REASON}"),
            CheckResult("identified sensor bias", NAME, "max |bias_ - injected bias|",
                        float(np.abs(est.bias_ - bias).max()), None, {"bound": 1e-4},
                        bool(np.abs(est.bias_ - bias).max() <= 1e-4),
                        "Kubus, Kroger & Wahl 2008 (static rows)", "noise-free", unit="N, N m",
                        status="consistency", reason=_REASON),
            CheckResult("compensated force at rest", NAME, "max |f| at the rest stops",
                        clean["rest_force_N"], None, {"bound": FORCE_LIMIT_N},
                        clean["rest_force_N"] < FORCE_LIMIT_N, _SRC, "noise-free sweep", unit="N",
                        status="consistency", reason=_REASON),
            CheckResult("compensated torque at rest", NAME, "max |tau| at the rest stops",
                        clean["rest_torque_Nm"], None, {"bound": TORQUE_LIMIT_NM},
                        clean["rest_torque_Nm"] < TORQUE_LIMIT_NM, _SRC, "noise-free sweep",
                        unit="N m", status="consistency", reason=_REASON),
        ]
        # the noisy run at rest: what is left is the low-passed noise, no pass/fail below that floor;
        # the check is only that the compensation leaves less than the raw noise
        a = noisy["processing"].smoothing
        sigma = np.r_[np.full(3, NOISE_N), np.full(3, NOISE_NM)]
        floor = sigma * math.sqrt(a / (2 - a))
        ratio = noisy["rest_rms"] / sigma
        checks.append(CheckResult(
            "noisy residual below the raw noise", NAME,
            "max over the six axes of (RMS at rest / the sensor's noise)", float(ratio.max()), None,
            {"bound": 1.0}, bool(ratio.max() < 1.0),
            "a first-order low-pass of white noise leaves sigma sqrt(a / (2 - a))", "noisy sweep",
            status="consistency", reason="below the noise floor a noisy sensor shows nothing: the "
            "residual is reported against the filtered noise (notes); the check is that the "
            "compensated, low-passed wrench holds less than the raw noise"))
        press, press_comp = self._press()
        at_rest = press.stop >= 0
        err = np.abs(press_comp[at_rest] - press.contact[at_rest])
        fn = float(press.normal_force[at_rest].mean())
        checks.append(CheckResult(
            "processed wrench = contact wrench", NAME,
            "max |processed - MujocoArm.contact_wrench| pressing the board (force part)",
            float(err[:, :3].max()), None, {"bound": 0.01},
            bool(err[:, :3].max() <= 0.01 and err[:, 3:].max() <= 0.001 and fn > 1.0),
            "MuJoCo force/torque sensors; SPEC: the wrench the tool exerts, base frame, tool site",
            f"pressing with {fn:.2f} N", unit="N", status="consistency",
            reason=f"sign and frame conventions (torque part {err[:, 3:].max():.2e} N m)"))
        if progress is not None:
            progress(1)
        notes = (
            f"Model load: {mass:g} kg at {np.round(cog, 4).tolist()} m (sensor frame). Identified "
            f"from {len(IDENTIFICATION_POSES)} static poses (noise-free sensor with a bias): "
            f"{est.mass_:.6f} kg at {np.round(est.cog_, 6).tolist()} m, residual RMS "
            f"{est.residual_rms_:.2e}. Sweep of {self.n_stops} stops, {self.move_s:g} s moves, "
            f"evaluated over the last {self.window_s:g} s of each {self.rest_s:g} s rest: largest "
            f"compensated |f| {clean['rest_force_N']:.2e} N, |tau| {clean['rest_torque_Nm']:.2e} "
            f"N m (limits {FORCE_LIMIT_N:g} N, {TORQUE_LIMIT_NM:g} N m); while moving (the tool's "
            f"inertial forces, not compensated) {clean['moving_force_N']:.3f} N, "
            f"{clean['moving_torque_Nm']:.4f} N m. With noise {NOISE_N:g} N / {NOISE_NM:g} N m and "
            f"a {LOWPASS_HZ:g} Hz low-pass: identified {noisy['estimator'].mass_:.5f} kg at "
            f"{np.round(noisy['estimator'].cog_, 5).tolist()} m; residual RMS at rest "
            f"{np.round(noisy['rest_rms'], 4).tolist()} (N, N m) against the filtered noise "
            f"{np.round(floor, 4).tolist()}. Pressing the board: the processed sensor wrench "
            f"equals the contact wrench within {float(err[:, :3].max()):.1e} N and "
            f"{float(err[:, 3:].max()):.1e} N m at {fn:.2f} N.")
        figure = FigureSpec(NAME, "tool-gravity", {
            "t": clean["sweep"].t, "raw": clean["sweep"].raw, "compensated": clean["compensated"],
            "noisy": noisy["compensated"], "rest": clean["sweep"].stop >= 0,
            "q": clean["sweep"].q, "force_limit_N": FORCE_LIMIT_N,
            "torque_limit_Nm": TORQUE_LIMIT_NM})
        return ScenarioOutcome(NAME, self.title, self.source, (), tuple(checks), (figure,),
                               notes=notes)
