"""A two-link arm in a vertical plane pressing a spring-mounted screen, as a MuJoCo model.

The thesis' experiment in two dimensions: the arm's tip meets a plate that
slides along x on a spring of stiffness ``k`` (N/m) with its front face at rest
at ``x = xc`` -- the screen of eq. (5.1), now met by a multibody arm through
MuJoCo's contact.  Joint 1 is at the origin, both hinges turn about y, gravity
acts along -z.

References
----------
E. Todorov, T. Erez, Y. Tassa, "MuJoCo: A physics engine for model-based
control", IROS 2012; Henriksson 2000, eq. (5.1) and ch. 8 (the extension to
more dimensions left as future work).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from .._core import validate as v
from .._core.errors import ParameterError

__all__ = ["PlanarArm", "mujoco_module", "TIP_RADIUS"]

#: Radius of the tip sphere (m); the tip position is its centre.
TIP_RADIUS = 0.01


@functools.cache
def mujoco_module():
    """MuJoCo, imported on first use."""
    import mujoco
    return mujoco


@dataclass(frozen=True)
class PlanarArm:
    """Geometry, inertia and world of the two-link arm.

    Parameters
    ----------
    lengths : (float, float)
        Link lengths (m).
    masses : (float, float)
        Link masses (kg), spread along each link (capsules).
    joint_damping : float
        Viscous friction of each joint (N m s/rad).
    torque_limit : float
        Actuator saturation of each joint (N m).
    screen_stiffness : float
        Spring of the screen ``k`` (N/m), eq. (5.1) in meters.
    screen_damping : float
        Damper of the screen (N s/m).
    screen_position : float
        ``xc`` (m): the x at which the tip (the centre of its sphere) meets the
        screen at rest.  The contact is frictionless (the screen of (5.1) only
        pushes along its normal).
    screen_height : (float, float)
        z range the plate covers (m).
    physics_dt : float
        MuJoCo's time step (s).
    """

    lengths: tuple[float, float] = (0.5, 0.4)
    masses: tuple[float, float] = (2.0, 1.0)
    joint_damping: float = 0.1
    torque_limit: float = 50.0
    screen_stiffness: float = 2000.0
    screen_damping: float = 20.0
    screen_position: float = 0.6
    screen_height: tuple[float, float] = (-0.4, 0.6)
    physics_dt: float = 0.001

    def __post_init__(self) -> None:
        for name in ("lengths", "masses", "screen_height"):
            val = getattr(self, name)
            try:
                a, b = (float(x) for x in val)
            except (TypeError, ValueError):
                raise ParameterError(f"PlanarArm.{name} = {val!r}: expected two numbers") from None
            object.__setattr__(self, name, (a, b))
        for i, x in enumerate(self.lengths + self.masses):
            what = "lengths" if i < 2 else "masses"
            v.positive(f"PlanarArm.{what}[{i % 2}]", x)
        lo, hi = self.screen_height
        if not lo < hi:
            raise ParameterError(f"PlanarArm.screen_height = {(lo, hi)}: expected low < high")
        v.nonnegative("PlanarArm.joint_damping", self.joint_damping)
        v.positive("PlanarArm.torque_limit", self.torque_limit)
        v.positive("PlanarArm.screen_stiffness", self.screen_stiffness)
        v.nonnegative("PlanarArm.screen_damping", self.screen_damping)
        v.real("PlanarArm.screen_position", self.screen_position)
        v.positive("PlanarArm.physics_dt", self.physics_dt)
        if self.screen_position >= sum(self.lengths) or self.screen_position <= 0:
            raise ParameterError(f"PlanarArm.screen_position = {self.screen_position}: expected "
                                 f"within the arm's reach (0, {sum(self.lengths):g}) m")

    def mjcf(self) -> str:
        """The MuJoCo XML of the arm and its screen."""
        l1, l2 = self.lengths
        m1, m2 = self.masses
        xc = self.screen_position
        zlo, zhi = self.screen_height
        half = 0.01                                   # plate half thickness (m)
        r = TIP_RADIUS                                # the face sits r beyond xc: the tip's
        face = xc + r                                 # centre meets it at x = xc
        zc, zh = 0.5 * (zlo + zhi), 0.5 * (zhi - zlo)
        return f"""
<mujoco model="forcekit planar arm">
  <option timestep="{self.physics_dt!r}" gravity="0 0 -9.81" integrator="implicitfast"/>
  <default><geom contype="0" conaffinity="0" solref="0.002 1" solimp="0.99 0.999 0.0005"/></default>
  <worldbody>
    <body name="link1">
      <joint name="q1" type="hinge" axis="0 -1 0" damping="{self.joint_damping!r}"/>
      <geom type="capsule" fromto="0 0 0 {l1!r} 0 0" size="0.02" mass="{m1!r}"/>
      <body name="link2" pos="{l1!r} 0 0">
        <joint name="q2" type="hinge" axis="0 -1 0" damping="{self.joint_damping!r}"/>
        <geom type="capsule" fromto="0 0 0 {l2!r} 0 0" size="0.015" mass="{m2!r}"/>
        <geom name="tip" type="sphere" pos="{l2!r} 0 0" size="{r!r}" mass="0.001"
              contype="1" conaffinity="0" condim="1"/>
        <site name="tip" pos="{l2!r} 0 0"/>
      </body>
    </body>
    <body name="screen" pos="{face + half!r} 0 {zc!r}">
      <joint name="screen" type="slide" axis="1 0 0" stiffness="{self.screen_stiffness!r}"
             damping="{self.screen_damping!r}"/>
      <geom name="plate" type="box" size="{half!r} 0.1 {zh!r}" mass="0.1" contype="0"
            conaffinity="1" condim="1"/>
    </body>
  </worldbody>
  <actuator>
    <motor joint="q1" ctrlrange="{-self.torque_limit!r} {self.torque_limit!r}" ctrllimited="true"/>
    <motor joint="q2" ctrlrange="{-self.torque_limit!r} {self.torque_limit!r}" ctrllimited="true"/>
  </actuator>
</mujoco>
"""

    @functools.cached_property
    def model(self):
        """The compiled ``mujoco.MjModel`` (built once per arm)."""
        return mujoco_module().MjModel.from_xml_string(self.mjcf())

    def inverse_kinematics(self, tip, elbow: str = "down") -> np.ndarray:
        """Joint angles (rad) that put the tip at ``(x, z)`` (m), closed form."""
        x, z = (float(t) for t in tip)
        l1, l2 = self.lengths
        c2 = (x * x + z * z - l1 * l1 - l2 * l2) / (2 * l1 * l2)
        if not -1.0 <= c2 <= 1.0:
            raise ParameterError(f"tip = {(x, z)}: out of reach; expected a point within "
                                 f"{abs(l1 - l2):g} to {l1 + l2:g} m of the base")
        s2 = math.sqrt(1.0 - c2 * c2) * (1.0 if elbow == "down" else -1.0)
        q2 = math.atan2(s2, c2)
        q1 = math.atan2(z, x) - math.atan2(l2 * s2, l1 + l2 * c2)
        return np.array([q1, q2])
