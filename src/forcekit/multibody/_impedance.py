"""Cartesian impedance control with force feedback: the thesis' (5.2)-(5.4) per task axis.

The impedance's desired contact force (what the tool should exert, base frame)::

    f_imp = K (x_r - x) + D (v_r - xdot)                                  (5.2)

and, with force feedback on the measured exerted wrench f, per axis::

    f_cmd = f_imp + Kc (f_imp - f) + (Kc / Ti) int (f_imp - f) dt         (5.3)-(5.4)
    tau   = J^T f_cmd + g(q) + c(q, w) (+ nullspace posture)

(:class:`~forcekit.multibody.TaskLaw` for the rest).  ``Kc`` (dimensionless)
makes the measured force follow the impedance's: at rest ``J^T f_cmd`` balances
the contact, so ``f_cmd = f`` and then ``f_imp = f`` whatever Kc, P or PI.
Against a spring surface of stiffness k at x_c along an axis, the rest point is
therefore the one of (5.5)-(5.6)::

    x_inf = (K x_r + k x_c) / (K + k),     F_inf = K (x_r - x_inf)

K and D may be zero (positive semi-definite): with K = D = 0 and Kc = 0 the law
commands no wrench and only compensates gravity (the arm floats).  For a pose
task the orientation error is the quaternion error and the rotational stiffness
``K_rot`` and damping ``D_rot`` act on it and on the angular velocity.

References
----------
N. Hogan, "Impedance control: an approach to manipulation", ASME J. Dyn. Syst.
Meas. Control 107, 1985; Henriksson 2000, eqs. (5.2)-(5.6); F. Caccavale, C.
Natale, B. Siciliano, L. Villani, "Six-DOF impedance control based on
angle/axis representations", IEEE Trans. Robotics and Automation 15(2), 1999
(the quaternion orientation error).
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
from ._task_law import TaskLaw, task_matrix

__all__ = ["CartesianImpedance"]

_INF = math.inf


def _axis_gains(name: str, value, size: int) -> np.ndarray:
    try:
        a = np.broadcast_to(np.asarray(value, dtype=float), (size,)).copy()
    except (TypeError, ValueError):
        raise ParameterError(f"{name} = {value!r}: expected a number or {size} numbers >= 0") from None
    if not np.all(np.isfinite(a)) or np.any(a < 0):
        raise ParameterError(f"{name} = {np.asarray(value).tolist()!r}: expected finite numbers >= 0")
    a.setflags(write=False)
    return a


def scale_tunables(K: float, D: float, what: str) -> tuple[Tunable, Tunable]:
    """The stiffness and damping scales ``K`` and ``D`` (1 = as built) of a task law."""
    return (Tunable("K", "", K, 0.0, _INF, f"the scale of the {what} stiffness matrices (1 = as "
                    "built, 0 = none); a stiffness is not negative"),
            Tunable("D", "", D, 0.0, _INF, f"the scale of the {what} damping matrices (1 = as built); "
                    "damping is not negative"))


@dataclass(frozen=True, eq=False)
class CartesianImpedance(TaskLaw):
    """Cartesian impedance control with force feedback, (5.2)-(5.4) per task axis.

    Parameters
    ----------
    arm : Arm
        The arm (its model copy: ``arm.kinematics()``).
    K_N_per_m, D_Ns_per_m : float, (3,) or (3, 3)
        Translational stiffness (N/m) and damping (N s/m), symmetric positive
        semi-definite.
    K_rot_Nm_per_rad, D_rot_Nms_per_rad : float, (3,) or (3, 3)
        Rotational stiffness and damping (pose task only).
    force_gain : float or (3 or 6,)
        Kc of (5.3), dimensionless, >= 0 (0: no force feedback).
    Ti_s : float
        The integral time of (5.4) (s); inf for P control.
    integral_limit_N : float
        The integral term's bound, per axis (N or N m): no wind-up while the
        torques saturate or out of contact.
    stiffness_scale, damping_scale : float
        The run-time tunable scales ``K`` and ``D`` of the matrices (1 = as built).
    **common
        See :class:`~forcekit.multibody.TaskLaw`: trajectory, Ts, velocity,
        observer_bandwidth_hz, wrench, gravity/Coriolis compensation,
        inertia_decoupling, task, nullspace posture, dls_damping.
    """

    _: KW_ONLY
    K_N_per_m: Any = 800.0
    D_Ns_per_m: Any = 60.0
    K_rot_Nm_per_rad: Any = 20.0
    D_rot_Nms_per_rad: Any = 1.0
    force_gain: Any = 0.0
    Ti_s: float = _INF
    integral_limit_N: float = 50.0
    stiffness_scale: float = 1.0
    damping_scale: float = 1.0

    def __post_init__(self) -> None:
        self._check_base()
        name = type(self).__name__
        for f in ("K_N_per_m", "D_Ns_per_m", "K_rot_Nm_per_rad", "D_rot_Nms_per_rad"):
            object.__setattr__(self, f, task_matrix(f"{name}.{f}", getattr(self, f)))
        object.__setattr__(self, "force_gain", _axis_gains(f"{name}.force_gain", self.force_gain,
                                                           self.task_size))
        object.__setattr__(self, "Ti_s", v.positive(f"{name}.Ti_s", self.Ti_s, allow_inf=True))
        if math.isfinite(self.Ti_s) and self.Ti_s < self.Ts:
            raise ParameterError(f"{name}.Ti_s = {self.Ti_s!r}: expected at least one period "
                                 f"Ts = {self.Ts:g} s (or inf for P control)")
        object.__setattr__(self, "integral_limit_N", v.positive(f"{name}.integral_limit_N",
                                                                self.integral_limit_N, allow_inf=True))
        object.__setattr__(self, "stiffness_scale", v.nonnegative(f"{name}.stiffness_scale",
                                                                  self.stiffness_scale))
        object.__setattr__(self, "damping_scale", v.nonnegative(f"{name}.damping_scale",
                                                                self.damping_scale))

    @functools.cached_property
    def stiffness(self) -> np.ndarray:
        """The task stiffness matrix (3x3 or 6x6) as built (before the scale)."""
        return self._block(self.K_N_per_m, self.K_rot_Nm_per_rad)

    @functools.cached_property
    def damping(self) -> np.ndarray:
        """The task damping matrix (3x3 or 6x6) as built (before the scale)."""
        return self._block(self.D_Ns_per_m, self.D_rot_Nms_per_rad)

    def _block(self, A: np.ndarray, B: np.ndarray) -> np.ndarray:
        if self.task == "position":
            return np.array(A)
        out = np.zeros((6, 6))
        out[:3, :3], out[3:, 3:] = A, B
        return out

    def _law_state_names(self) -> tuple[str, ...]:
        return tuple(f"integral[{i}]" for i in range(self.task_size))

    def tunable(self) -> dict[str, Tunable]:
        """``K`` and ``D``: scales of the stiffness and damping (bumpless ramps)."""
        return {t.name: t for t in scale_tunables(self.stiffness_scale, self.damping_scale,
                                                  "impedance's")}

    def _tunable_fields(self) -> dict[str, str]:
        return {"K": "stiffness_scale", "D": "damping_scale"}

    def impedance_force(self, p, s) -> np.ndarray:
        """``f_imp = K (x_r - x) + D (v_r - xdot)`` of this sample (scales from ``p``)."""
        e, de = s.error()
        return p[0] * (self.stiffness @ e) + p[1] * (self.damping @ de)

    def _task_command(self, p, law_state: np.ndarray, s) -> np.ndarray:
        f_imp = self.impedance_force(p, s)
        Kc = self.force_gain
        if not np.any(Kc > 0):
            return f_imp
        y = f_imp - s.wrench[: self.task_size]
        f_cmd = f_imp + Kc * y
        if math.isfinite(self.Ti_s):
            mt = self.task_size
            integral = law_state[:mt]
            integral += self.Ts * y
            term = Kc / self.Ti_s * integral
            bound = self.integral_limit_N
            clipped = np.clip(term, -bound, bound)
            # hold the integral where its term is at the bound (no wind-up)
            with np.errstate(invalid="ignore", divide="ignore"):
                integral[:] = np.where(term != clipped, clipped * self.Ti_s / np.where(Kc > 0, Kc, 1.0),
                                       integral)
            f_cmd = f_cmd + clipped
        return f_cmd

    def equilibrium(self, *, direction, surface_stiffness_N_per_m: float, reference_m: float,
                    surface_m: float) -> tuple[float, float]:
        """The rest point (5.5)-(5.6) along the unit ``direction`` d (into the surface).

        ``K = d^T K d`` (this law's stiffness along d, scaled), ``k`` the
        surface's stiffness, ``x_r`` and ``x_c`` the reference's and the
        resting surface's coordinates along d (m): returns ``(x_inf, F_inf)``
        with ``x_inf = (K x_r + k x_c)/(K + k)`` and ``F_inf = K (x_r - x_inf)``
        (the surface only pushes: no contact when ``x_r <= x_c``).
        """
        d = np.asarray(direction, dtype=float)
        d = d / np.linalg.norm(d)
        K = self.stiffness_scale * float(d @ np.asarray(self.stiffness)[:3, :3] @ d)
        k = v.positive("surface_stiffness_N_per_m", surface_stiffness_N_per_m)
        xr, xc = float(reference_m), float(surface_m)
        if xr <= xc or K == 0.0:
            return xr, 0.0
        x_inf = (K * xr + k * xc) / (K + k)
        return x_inf, K * (xr - x_inf)
