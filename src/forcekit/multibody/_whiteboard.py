"""The whiteboard the pen draws on: a plate on a spring along its normal, tilted about a
horizontal axis -- the screen of eq. (5.1) in three dimensions.

The board's plane is spanned by ``u = (1, 0, 0)`` (horizontal, the tilt axis) and
``v = (0, sin t, cos t)`` (up the board, leaning away from the arm for a positive
tilt ``t``).  The arm stands on the side of smaller y; ``push_direction = (0, cos t,
-sin t)`` points into the board.  A tilt makes the surface's distance along y change
with height, so a pen that moves in a vertical plane presses harder at one end of
the stroke than at the other: the thesis' Figs 5.6-5.8.

References
----------
Henriksson 2000, eq. (5.1) (the screen on a spring) and Figs 5.6-5.8 (the tilted
whiteboard); E. Todorov, T. Erez, Y. Tassa, "MuJoCo: A physics engine for
model-based control", IROS 2012 (the contact).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .._core import validate as v
from .._core.errors import ParameterError

__all__ = ["Whiteboard", "BOARD_BODY", "BOARD_GEOM", "BOARD_JOINT"]

#: Names the board's elements take in an arm's model.
BOARD_BODY, BOARD_GEOM, BOARD_JOINT = "whiteboard", "whiteboard", "whiteboard_spring"

_HALF_THICKNESS = 0.01      # m: the plate's half thickness (a box behind the surface)


@dataclass(frozen=True)
class Whiteboard:
    """A spring-mounted whiteboard facing the arm, tilted about its horizontal axis.

    Parameters
    ----------
    tilt_deg : float
        Tilt about the horizontal axis ``u = x`` lying in the board (degrees, in
        (-45, 45)): positive leans the top away from the arm.
    distance_m : float
        Where the resting surface meets the drawing centre: the surface point at
        the circle centre is ``(centre_m[0], distance_m, centre_m[1])``, so at zero
        tilt ``distance_m`` is the distance from the base along the normal (y), and
        the drawing centre stays put when the tilt changes.  It is the surface the
        pen tip's centre (the tool site) meets: the plate's face sits the tip
        radius beyond it.
    stiffness_N_per_m, damping_Ns_per_m : float
        The board's spring and damper along its normal (the screen of (5.1)).
    centre_m : (float, float)
        The drawing centre's ``(x, z)`` in the base frame (m).
    size_m : (float, float)
        The plate's width (along u) and height (along v) (m), centred on the drawing
        centre.

    References
    ----------
    Henriksson 2000, eq. (5.1), Figs 5.6-5.8.
    """

    tilt_deg: float = 0.0
    distance_m: float = 0.2
    stiffness_N_per_m: float = 5000.0
    damping_Ns_per_m: float = 50.0
    centre_m: tuple[float, float] = (1.0, 0.75)
    size_m: tuple[float, float] = (0.6, 0.6)

    def __post_init__(self) -> None:
        tilt = v.real("Whiteboard.tilt_deg", self.tilt_deg)
        if not -45.0 < tilt < 45.0:
            raise ParameterError(f"Whiteboard.tilt_deg = {tilt!r}: expected a tilt within (-45, 45) degrees")
        v.positive("Whiteboard.distance_m", self.distance_m)
        v.positive("Whiteboard.stiffness_N_per_m", self.stiffness_N_per_m)
        v.nonnegative("Whiteboard.damping_Ns_per_m", self.damping_Ns_per_m)
        for name in ("centre_m", "size_m"):
            val = getattr(self, name)
            try:
                a, b = (float(x) for x in val)
            except (TypeError, ValueError):
                raise ParameterError(f"Whiteboard.{name} = {val!r}: expected two numbers (m)") from None
            if not (math.isfinite(a) and math.isfinite(b)):
                raise ParameterError(f"Whiteboard.{name} = {val!r}: expected two finite numbers (m)")
            object.__setattr__(self, name, (a, b))
        if min(self.size_m) <= 0:
            raise ParameterError(f"Whiteboard.size_m = {self.size_m!r}: expected a positive width and height (m)")

    # --- geometry ---------------------------------------------------------------
    @property
    def tilt_rad(self) -> float:
        return math.radians(self.tilt_deg)

    @property
    def push_direction(self) -> np.ndarray:
        """Unit vector in the base frame pointing INTO the board (along its normal)."""
        t = self.tilt_rad
        return np.array([0.0, math.cos(t), -math.sin(t)])

    @property
    def axis_u(self) -> np.ndarray:
        """The board's horizontal in-plane axis (unit, base frame): the tilt axis."""
        return np.array([1.0, 0.0, 0.0])

    @property
    def axis_v(self) -> np.ndarray:
        """The board's upward in-plane axis (unit, base frame)."""
        t = self.tilt_rad
        return np.array([0.0, math.sin(t), math.cos(t)])

    @property
    def surface_point(self) -> np.ndarray:
        """The resting surface's point at the drawing centre (base frame, m)."""
        return np.array([self.centre_m[0], self.distance_m, self.centre_m[1]])

    def depth(self, p) -> float:
        """Signed distance of the point ``p`` (3,) beyond the resting surface along
        :attr:`push_direction` (m; > 0: inside the board)."""
        p = np.asarray(p, dtype=float)
        return float(self.push_direction @ (p - self.surface_point))

    def circle(self, radius_m: float, n: int = 64) -> np.ndarray:
        """``n`` points (n, 3) of a circle of ``radius_m`` on the resting surface around
        the drawing centre."""
        v.positive("radius_m", radius_m)
        phi = np.linspace(0.0, 2 * math.pi, n, endpoint=False)
        return (self.surface_point + radius_m * (np.cos(phi)[:, None] * self.axis_u
                                                 + np.sin(phi)[:, None] * self.axis_v))

    # --- the model ----------------------------------------------------------------
    def add_to(self, spec, tip_radius_m: float) -> None:
        """Add the board (a body on a slide joint along its normal) to a ``mujoco.MjSpec``.

        The plate's face sits ``tip_radius_m`` beyond :attr:`surface_point`, so the
        pen tip's centre meets it on the resting surface; gravity is compensated on
        the plate (``gravcomp``), so at rest the spring holds it at zero displacement
        whatever the tilt.  Only the pen tip collides with it (``conaffinity``).
        """
        import mujoco

        d = self.push_direction
        centre = self.surface_point + (tip_radius_m + _HALF_THICKNESS) * d
        t = self.tilt_rad
        # the plate's local frame: x = u, y = d (its thickness), z = v: a rotation about x
        quat = [math.cos(-t / 2), math.sin(-t / 2), 0.0, 0.0]
        body = spec.worldbody.add_body(name=BOARD_BODY, pos=centre.tolist(), quat=quat, gravcomp=1.0)
        body.add_joint(name=BOARD_JOINT, type=mujoco.mjtJoint.mjJNT_SLIDE, axis=[0.0, 1.0, 0.0],
                       stiffness=self.stiffness_N_per_m, damping=self.damping_Ns_per_m)
        w, h = self.size_m
        body.add_geom(name=BOARD_GEOM, type=mujoco.mjtGeom.mjGEOM_BOX,
                      size=[w / 2, _HALF_THICKNESS, h / 2], mass=0.5, contype=0, conaffinity=2,
                      condim=1, rgba=[0.95, 0.95, 0.95, 1.0])
