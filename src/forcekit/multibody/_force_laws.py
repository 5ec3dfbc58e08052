"""Force control along a surface normal: direct, hybrid and parallel force/position control.

All three hold the normal force ``F_n = d . f`` (``d`` the unit push direction
into the surface, ``f`` the measured wrench the tool exerts, base frame) at the
reference ``F_ref`` while the tool follows the trajectory in the surface's
plane (:class:`~forcekit.multibody.TaskLaw` for the model, velocities, wrench
and torque).  With ``S = d d^T`` and ``e_F = F_ref - F_n``:

* :class:`DirectForce`, the thesis' Fig 2.1 in 3-D: an outer PI on the force
  error moves the inner impedance loop's reference along the normal,
  ``x_r' = x_r + (F_ref / K_n + Kf e_F + (Kf / Ti) int e_F) d`` (``K_n = d^T K d``:
  the feed-forward puts the reference where the inner loop alone would give
  F_ref against a rigid surface at ``x_r``), inner loop
  ``F = K (x_r' - x) + D (v_r - xdot)``.
* :class:`HybridForcePosition` (Raibert and Craig 1981): the selection matrices
  split the task space, position PD in the plane ``(I - S)``, explicit force
  control along the normal ``S``::

      F = (I - S) (Kp (x_r - x) + Kd (v_r - xdot))
          + d (F_ref + Kf e_F + (1 / Ti) int e_F - Kd_n d . xdot)

* :class:`ParallelForcePosition` (Chiaverini and Sciavicco 1993): both loops
  act in every direction, the force loop's integral along the normal, where a
  force is asked for, so it dominates there at rest::

      F = Kp (x_r - x) + Kd (v_r - xdot) + f_r + Kf (f_r - f) + (1 / Ti) d int e_F,
      f_r = F_ref d

  At rest along d the position loop's pull is cancelled by the integral and
  F_n = F_ref; in the plane the position loop alone sets the rest point
  (stiffened by 1 + Kf against a compliant environment).

For a pose task the orientation is held by ``K_rot``/``D_rot`` on the quaternion
error in all three.  ``F_ref`` (N), the stiffness scale ``K`` and the damping
scale ``D`` are run-time tunable (bumpless ramps).

References
----------
M. H. Raibert, J. J. Craig, "Hybrid position/force control of manipulators",
ASME J. Dyn. Syst. Meas. Control 103(2), 1981; S. Chiaverini, L. Sciavicco,
"The parallel approach to force/position control of robotic manipulators",
IEEE Trans. Robotics and Automation 9(4), 1993; B. Siciliano, L. Villani,
*Robot Force Control*, Kluwer 1999, ch. 3-4; Henriksson 2000, Fig 2.1.
"""

from __future__ import annotations

import functools
import math
from dataclasses import KW_ONLY, dataclass
from typing import Any

import numpy as np

from .._core import validate as v
from .._core.errors import ParameterError
from ..control import Tunable
from ._impedance import scale_tunables
from ._task_law import TaskLaw, task_matrix
from ._trajectory import unit_vector

__all__ = ["DirectForce", "HybridForcePosition", "ParallelForcePosition"]

_INF = math.inf


def _direction(name: str, value) -> np.ndarray:
    return unit_vector(name, value, 3, "direction (3 numbers)",
                       "direction (3 finite numbers), e.g. Whiteboard.push_direction")


@dataclass(frozen=True, eq=False)
class _ForceLaw(TaskLaw):
    """The common part: the push direction, the force reference and its PI."""

    reference_unit = "N"

    _: KW_ONLY
    push_direction: Any = None
    force_reference_N: float = 5.0
    force_gain: float = 2.0
    Ti_s: float = 0.02
    K_rot_Nm_per_rad: Any = 20.0
    D_rot_Nms_per_rad: Any = 1.0
    integral_limit_N: float = 50.0
    contact_threshold_N: float = 0.5
    Kd_normal_Ns_per_m: float = 150.0
    stiffness_scale: float = 1.0
    damping_scale: float = 1.0

    def _check_force(self) -> None:
        self._check_base()
        name = type(self).__name__
        if self.push_direction is None:
            board = getattr(self.arm, "board", None)
            if board is None:
                raise ParameterError(f"{name}.push_direction = None: expected a direction into the "
                                     "surface (the arm has no board to take it from)")
            object.__setattr__(self, "push_direction", board.push_direction)
        object.__setattr__(self, "push_direction", _direction(f"{name}.push_direction",
                                                              self.push_direction))
        object.__setattr__(self, "force_reference_N", v.real(f"{name}.force_reference_N",
                                                             self.force_reference_N))
        object.__setattr__(self, "force_gain", v.nonnegative(f"{name}.force_gain", self.force_gain))
        object.__setattr__(self, "Ti_s", v.positive(f"{name}.Ti_s", self.Ti_s, allow_inf=True))
        if math.isfinite(self.Ti_s) and self.Ti_s < self.Ts:
            raise ParameterError(f"{name}.Ti_s = {self.Ti_s!r}: expected at least one period "
                                 f"Ts = {self.Ts:g} s (or inf for no integral action)")
        for f in ("K_rot_Nm_per_rad", "D_rot_Nms_per_rad"):
            object.__setattr__(self, f, task_matrix(f"{name}.{f}", getattr(self, f)))
        object.__setattr__(self, "integral_limit_N", v.positive(f"{name}.integral_limit_N",
                                                                self.integral_limit_N, allow_inf=True))
        object.__setattr__(self, "contact_threshold_N", v.nonnegative(f"{name}.contact_threshold_N",
                                                                      self.contact_threshold_N))
        object.__setattr__(self, "Kd_normal_Ns_per_m", v.nonnegative(f"{name}.Kd_normal_Ns_per_m",
                                                                     self.Kd_normal_Ns_per_m))
        object.__setattr__(self, "stiffness_scale", v.nonnegative(f"{name}.stiffness_scale",
                                                                  self.stiffness_scale))
        object.__setattr__(self, "damping_scale", v.nonnegative(f"{name}.damping_scale",
                                                                self.damping_scale))

    @functools.cached_property
    def selection(self) -> np.ndarray:
        """``S = d d^T``: the force-controlled subspace (3x3)."""
        d = self.push_direction
        S = np.outer(d, d)
        S.setflags(write=False)
        return S

    @functools.cached_property
    def plane_selection(self) -> np.ndarray:
        """``I - S``: the position-controlled subspace (3x3)."""
        P = np.eye(3) - self.selection
        P.setflags(write=False)
        return P

    def _law_state_names(self) -> tuple[str, ...]:
        return ("force_integral",)

    def tunable(self) -> dict[str, Tunable]:
        """``K``, ``D`` (scales, 1 = as built) and ``F_ref`` (N), for bumpless ramps."""
        K, D = scale_tunables(self.stiffness_scale, self.damping_scale, "position loop's")
        F = Tunable("F_ref", "N", self.force_reference_N, -self.integral_limit_N,
                    self.integral_limit_N, "the normal-force reference (pushing is positive); "
                    "inside the integral's bound", low_open=False, high_open=False)
        return {t.name: t for t in (K, D, F)}

    def _tunable_fields(self) -> dict[str, str]:
        return {"K": "stiffness_scale", "D": "damping_scale", "F_ref": "force_reference_N"}

    def normal_force(self, s) -> float:
        """The measured normal force ``F_n = d . f`` (N) of this sample."""
        return float(self.push_direction @ s.wrench[:3])

    def _integrate(self, law_state: np.ndarray, error: float, F_n: float) -> None:
        # out of contact the force error only says "no contact": integrating it would wind the
        # integral up during the approach and slam the pen into the surface, and a negative
        # integral (press less) would hold the pen away after a bounce, so it is dropped
        if F_n >= self.contact_threshold_N:
            law_state[0] += self.Ts * error
        elif law_state[0] < 0.0:
            law_state[0] = 0.0

    def _force_integral(self, law_state: np.ndarray, error: float, scale: float, F_n: float) -> float:
        """Advance ``int e_F`` (in contact) and return ``scale * int e_F`` within the bound."""
        if not math.isfinite(self.Ti_s):
            return 0.0
        self._integrate(law_state, error, F_n)
        term = scale * law_state[0]
        bound = self.integral_limit_N
        if abs(term) > bound and scale > 0:
            term = math.copysign(bound, term)
            law_state[0] = term / scale
        return term

    def _rotation(self, p, s, e_full, de_full) -> np.ndarray:
        # the orientation part of a pose task: PD on the quaternion error
        return p[0] * (self.K_rot_Nm_per_rad @ e_full[3:]) + p[1] * (self.D_rot_Nms_per_rad @ de_full[3:])

    def _finish(self, p, s, F3: np.ndarray) -> np.ndarray:
        if self.task == "position":
            return F3
        e, de = s.error()
        return np.concatenate([F3, self._rotation(p, s, e, de)])


@dataclass(frozen=True, eq=False)
class DirectForce(_ForceLaw):
    """Direct force control (Fig 2.1 in 3-D): an outer PI on the normal force moves the
    inner impedance loop's reference along the normal.

    Parameters
    ----------
    arm : Arm
    push_direction : (3,) array or None
        Unit direction into the surface (None: ``arm.board.push_direction``).
    force_reference_N : float
        F_ref (N), the tunable ``F_ref``.
    force_gain : float
        Kf of the outer PI (m/N): metres of reference per newton of error.
    Ti_s : float
        Its integral time (s); inf for P only.
    K_N_per_m, D_Ns_per_m : float, (3,) or (3, 3)
        The inner impedance loop (N/m, N s/m).
    **common
        See :class:`~forcekit.multibody.TaskLaw` and :class:`HybridForcePosition`.
    """

    _: KW_ONLY
    K_N_per_m: Any = 4000.0
    D_Ns_per_m: Any = 150.0
    force_gain: float = 5e-4          # m/N here: metres of reference per newton of error

    def __post_init__(self) -> None:
        self._check_force()
        for f in ("K_N_per_m", "D_Ns_per_m"):
            object.__setattr__(self, f, task_matrix(f"DirectForce.{f}", getattr(self, f)))
        if float(self.push_direction @ self.K_N_per_m @ self.push_direction) <= 0:
            raise ParameterError(f"DirectForce.K_N_per_m = {self.K_N_per_m.tolist()!r}: expected a "
                                 "positive stiffness along push_direction (the inner loop makes the force)")

    def _law_state_names(self) -> tuple[str, ...]:
        return ("force_integral",)

    def _task_command(self, p, law_state: np.ndarray, s) -> np.ndarray:
        d = self.push_direction
        K, D = p[0] * self.K_N_per_m, p[1] * self.D_Ns_per_m
        F_ref = float(p[2])
        F_n = self.normal_force(s)
        e_F = F_ref - F_n
        K_n = float(d @ K @ d)
        ff = F_ref / K_n if K_n > 0 else 0.0
        kf = self.force_gain
        integral = self._force_integral(law_state, e_F, kf / self.Ti_s if math.isfinite(self.Ti_s)
                                        else 0.0, F_n)
        shift = ff + kf * e_F + integral
        x_r = s.position_r + shift * d
        xdot = s.velocity_task[:3]
        F3 = (K @ (x_r - s.position) + D @ (s.velocity_r - xdot)
              - p[1] * self.Kd_normal_Ns_per_m * float(d @ xdot) * d)
        return self._finish(p, s, F3)

    def _force_integral(self, law_state, error, scale, F_n):
        # the outer PI's integral is in metres of reference: bounded so that the inner loop's
        # force K_n times it stays within integral_limit_N
        if not math.isfinite(self.Ti_s):
            return 0.0
        self._integrate(law_state, error, F_n)
        d = self.push_direction
        K_n = float(d @ self.K_N_per_m @ d)
        limit_m = self.integral_limit_N / K_n
        term = scale * law_state[0]
        if abs(term) > limit_m and scale > 0:
            term = math.copysign(limit_m, term)
            law_state[0] = term / scale
        return term


@dataclass(frozen=True, eq=False)
class HybridForcePosition(_ForceLaw):
    """Hybrid force/position control with selection matrices (Raibert and Craig 1981).

    Parameters
    ----------
    arm : Arm
    push_direction : (3,) array or None
        Unit direction into the surface (None: ``arm.board.push_direction``).
    force_reference_N : float
        F_ref (N), fed forward and tracked (the tunable ``F_ref``).
    Kp_N_per_m, Kd_Ns_per_m : float, (3,) or (3, 3)
        The position PD, acting in the plane ``I - S`` only.
    Kd_normal_Ns_per_m : float
        Damping along the normal (N s/m): the force loop's velocity feedback.
    force_gain : float
        Kf, the proportional gain on the force error (dimensionless).
    Ti_s : float
        The force integral's time (s): ``(1/Ti) int e_F`` (N); inf for none.
    **common
        See :class:`~forcekit.multibody.TaskLaw`.
    """

    _: KW_ONLY
    Kp_N_per_m: Any = 4000.0
    Kd_Ns_per_m: Any = 150.0
    Kd_normal_Ns_per_m: float = 300.0     # all the damping along d: the PD acts in the plane

    def __post_init__(self) -> None:
        self._check_force()
        for f in ("Kp_N_per_m", "Kd_Ns_per_m"):
            object.__setattr__(self, f, task_matrix(f"HybridForcePosition.{f}", getattr(self, f)))

    def _task_command(self, p, law_state: np.ndarray, s) -> np.ndarray:
        d, P = self.push_direction, self.plane_selection
        F_ref = float(p[2])
        F_n = self.normal_force(s)
        e_F = F_ref - F_n
        xdot = s.velocity_task[:3]
        position = P @ (p[0] * (self.Kp_N_per_m @ (s.position_r - s.position))
                        + p[1] * (self.Kd_Ns_per_m @ (s.velocity_r - xdot)))
        integral = self._force_integral(law_state, e_F, 1.0 / self.Ti_s if math.isfinite(self.Ti_s)
                                        else 0.0, F_n)
        force = F_ref + self.force_gain * e_F + integral - p[1] * self.Kd_normal_Ns_per_m * float(d @ xdot)
        return self._finish(p, s, position + force * d)


@dataclass(frozen=True, eq=False)
class ParallelForcePosition(_ForceLaw):
    """Parallel force/position control (Chiaverini and Sciavicco 1993): position and force
    loops in every direction, the force loop's integral along the normal.

    Parameters
    ----------
    arm : Arm
    push_direction : (3,) array or None
        Unit direction into the surface (None: ``arm.board.push_direction``).
    force_reference_N : float
        F_ref (N): the force reference ``f_r = F_ref d`` (the tunable ``F_ref``).
    Kp_N_per_m, Kd_Ns_per_m : float, (3,) or (3, 3)
        The position PD, in every direction.
    force_gain : float
        Kf, the proportional force feedback (dimensionless), every direction.
    Ti_s : float
        The integral time of the force loop along d (s); finite: the force
        loop dominates along d at rest.
    **common
        See :class:`~forcekit.multibody.TaskLaw`.
    """

    _: KW_ONLY
    Kp_N_per_m: Any = 4000.0
    Kd_Ns_per_m: Any = 150.0

    def __post_init__(self) -> None:
        self._check_force()
        for f in ("Kp_N_per_m", "Kd_Ns_per_m"):
            object.__setattr__(self, f, task_matrix(f"ParallelForcePosition.{f}", getattr(self, f)))

    def _task_command(self, p, law_state: np.ndarray, s) -> np.ndarray:
        d = self.push_direction
        F_ref = float(p[2])
        f = s.wrench[:3]
        f_r = F_ref * d
        F_n = float(d @ f)
        e_F = F_ref - F_n
        position = (p[0] * (self.Kp_N_per_m @ (s.position_r - s.position))
                    + p[1] * (self.Kd_Ns_per_m @ (s.velocity_r - s.velocity_task[:3])))
        integral = self._force_integral(law_state, e_F, 1.0 / self.Ti_s if math.isfinite(self.Ti_s)
                                        else 0.0, F_n)
        damping = p[1] * self.Kd_normal_Ns_per_m * float(d @ s.velocity_task[:3])
        force = f_r + self.force_gain * (f_r - f) + (integral - damping) * d
        return self._finish(p, s, position + force)
