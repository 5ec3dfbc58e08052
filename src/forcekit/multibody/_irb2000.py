"""The shipped arm: three joints shaped like the ABB IRB2000's joints 1-3, with a pen.

Joint 1 turns about the vertical z; joints 2 and 3 turn about the horizontal axis
y (at ``q1 = 0``), so they move the wrist in the vertical x-z plane.  The pen sits
on a six-axis F/T sensor at the wrist and points sideways, along the joints' axis
y: joints 2 and 3 draw in the board's plane (x-z) and joint 1 moves the pen tip
along the board's normal (y), as in the thesis' whiteboard experiment (Figs
5.6-5.8).

Dimensions and masses are this model's, chosen to be like an IRB2000's (not
measured ones): joint 2 at 0.75 m above the base, an upper arm of 0.71 m (joint 2
to joint 3), a forearm of 0.85 m (joint 3 to the wrist) -- a reach of 1.56 m from
the shoulder.  At zero angles the upper arm stands vertical and the forearm points
along +x; positive q2 leans the upper arm forward, positive q3 lowers the forearm.

``flexible=True`` makes each joint the two-mass joint of the thesis' eq. (4.7): a
rotor body (the motor, inertia ``J1`` as armature, viscous friction ``D1``, the
joint's Coulomb friction) next to the arm body (``D2``), joined by a spring ``k``
and damper ``d`` -- a MuJoCo fixed tendon over the two hinge joints, so the spring
torque is ``k (phi2 - phi1) + d (w2 - w1)``.  The parameters are those of
:func:`forcekit.models.irb2000_joint1` (its physical ``J1, J2, k, d, D1, D2``,
motor side) scaled per joint by ``s = J_link / J2``, where ``J_link`` is that
joint's arm inertia in this model (the rigid mass matrix's diagonal at the
scaling pose :data:`SCALING_POSE`): every inertia, spring and damper is multiplied
by the same ``s``, so each joint keeps the identified joint's resonance (~141
rad/s), anti-resonance (~92 rad/s) and damping ratios, expressed on the arm side
(angles in arm rad, the gear folded in).  The encoders read the motor side.

References
----------
Henriksson 2000, eq. (4.7) and Figs 5.6-5.8; M. W. Spong, "Modeling and control of
elastic joint robots", J. Dyn. Sys. Meas. Control 109, 1987 (the flexible joint:
a rotor and a link joined by a torsional spring); E. Todorov, T. Erez, Y. Tassa,
"MuJoCo: A physics engine for model-based control", IROS 2012.
"""

from __future__ import annotations

import functools
import math

import numpy as np

from .._core import validate as v
from .._core.errors import ParameterError
from ._kinematics import full_mass_matrix
from ._description import SENSOR_SITE, TIP_GEOM, TOOL_SITE, Arm
from ._whiteboard import Whiteboard

__all__ = ["irb2000_arm", "IRB2000_GEOMETRY", "SCALING_POSE", "flexible_joint_parameters"]

#: This model's dimensions (m): joint 2's height, upper arm, forearm.
IRB2000_GEOMETRY = {"shoulder_height_m": 0.75, "upper_arm_m": 0.71, "forearm_m": 0.85}
_MASSES = {"column_kg": 30.0, "upper_arm_kg": 16.0, "forearm_kg": 10.0}
#: The pose (rad) at which each joint's arm inertia is taken for the flexible scaling.
SCALING_POSE = (0.0, 0.3, 0.6)
#: The pen tip's sphere radius (m).
TIP_RADIUS = 0.005
_JOINTS = ("joint1", "joint2", "joint3")
_AXES = ("0 0 1", "0 1 0", "0 1 0")
#: Where the pen tip starts, before the board's centre along its normal (m).
HOME_STANDOFF_M = 0.02


def _triple(name: str, value) -> tuple[float, float, float]:
    arr = np.atleast_1d(np.asarray(value, dtype=float))
    if arr.shape not in ((1,), (3,)) or not np.all(np.isfinite(arr)) or np.any(arr < 0):
        raise ParameterError(f"{name} = {value!r}: expected one non-negative value or three")
    return tuple(float(x) for x in np.broadcast_to(arr, (3,)))


def _mjcf(*, pen_length_m, tool_mass_kg, torque, friction, damping, flexible, flex, dt) -> str:
    """The MJCF of the arm (no board). ``flex``: per joint (J1, k, d, D1, D2) when flexible."""
    h, l2, l3 = (IRB2000_GEOMETRY[k] for k in ("shoulder_height_m", "upper_arm_m", "forearm_m"))
    mc, mu, mf = (_MASSES[k] for k in ("column_kg", "upper_arm_kg", "forearm_kg"))
    L, r = pen_length_m, TIP_RADIUS
    cog = 0.4 * L                       # the pen holder and pen: centre of gravity along the pen
    pen_inertia = tool_mass_kg * L * L / 12 + 1e-6
    pos = ("0 0 0", f"0 0 {h!r}", f"0 0 {l2!r}")

    def joint(i: int) -> str:
        j, ax = _JOINTS[i], _AXES[i]
        if not flexible:
            return (f'<joint name="{j}" type="hinge" axis="{ax}" damping="{damping[i]!r}" '
                    f'frictionloss="{friction[i]!r}" armature="{flex[i][0] if flex else 0.0!r}"/>')
        return f'<joint name="{j}" type="hinge" axis="{ax}" damping="{flex[i][4]!r}"/>'

    def rotor(i: int) -> str:
        if not flexible:
            return ""
        J1, _, _, D1, _ = flex[i]
        return (f'<body name="{_JOINTS[i]}_rotor" pos="{pos[i]}">'
                f'<inertial pos="0 0 0" mass="0.001" diaginertia="1e-6 1e-6 1e-6"/>'
                f'<joint name="{_JOINTS[i]}_motor" type="hinge" axis="{_AXES[i]}" armature="{J1!r}" '
                f'damping="{D1!r}" frictionloss="{friction[i]!r}"/></body>')

    tendons = ""
    if flexible:
        tendons = "<tendon>" + "".join(
            f'<fixed name="{j}_spring" stiffness="{flex[i][1]!r}" damping="{flex[i][2]!r}" springlength="0">'
            f'<joint joint="{j}" coef="1"/><joint joint="{j}_motor" coef="-1"/></fixed>'
            for i, j in enumerate(_JOINTS)) + "</tendon>"
    return f"""
<mujoco model="forcekit irb2000-like arm">
  <option timestep="{dt!r}" gravity="0 0 -9.81" integrator="implicitfast"/>
  <default><geom contype="0" conaffinity="0" solref="0.002 1" solimp="0.99 0.999 0.0005"/></default>
  <worldbody>
    <geom name="pedestal" type="cylinder" size="0.25 0.05" pos="0 0 -0.05" rgba="0.3 0.3 0.3 1"/>
    {rotor(0)}
    <body name="column" pos="{pos[0]}">
      {joint(0)}
      <geom type="cylinder" fromto="0 0 0 0 0 {h!r}" size="0.12" mass="{mc!r}" rgba="0.9 0.5 0.1 1"/>
      {rotor(1)}
      <body name="upper_arm" pos="{pos[1]}">
        {joint(1)}
        <geom type="capsule" fromto="0 0 0 0 0 {l2!r}" size="0.06" mass="{mu!r}" rgba="0.9 0.5 0.1 1"/>
        {rotor(2)}
        <body name="forearm" pos="{pos[2]}">
          {joint(2)}
          <geom type="capsule" fromto="0 0 0 {l3!r} 0 0" size="0.05" mass="{mf!r}" rgba="0.9 0.5 0.1 1"/>
          <body name="pen" pos="{l3!r} 0 0">
            <inertial pos="0 {cog!r} 0" mass="{tool_mass_kg!r}" diaginertia="{pen_inertia!r} 1e-5 {pen_inertia!r}"/>
            <site name="{SENSOR_SITE}" pos="0 0 0" size="0.02"/>
            <geom type="cylinder" fromto="0 0 0 0 0.02 0" size="0.04" rgba="0.2 0.2 0.2 1"/>
            <geom type="capsule" fromto="0 0.02 0 0 {L - r!r} 0" size="0.008" rgba="0.1 0.1 0.8 1"/>
            <geom name="{TIP_GEOM}" type="sphere" pos="0 {L!r} 0" size="{r!r}" contype="2"
                  conaffinity="0" condim="1" rgba="0.1 0.1 0.1 1"/>
            <site name="{TOOL_SITE}" pos="0 {L!r} 0" size="0.006"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
  {tendons}
</mujoco>
"""


def flexible_joint_parameters(link_inertia_kgm2) -> list[tuple[float, float, float, float, float]]:
    """Per joint ``(J1, k, d, D1, D2)`` (arm side): :func:`forcekit.models.irb2000_joint1`'s
    physical parameters scaled by ``J_link / J2`` (see the module docstring)."""
    import warnings

    from ..models import irb2000_joint1

    with warnings.catch_warnings():          # its free fit is not quite physical: known, documented
        warnings.simplefilter("ignore")
        p = irb2000_joint1().physical()
    out = []
    for J in link_inertia_kgm2:
        s = float(J) / p.J2
        out.append((s * p.J1, s * p.k, s * p.d, s * p.D1, s * p.D2))
    return out


@functools.lru_cache(maxsize=8)
def _link_inertia(pen_length_m: float, tool_mass_kg: float) -> tuple[float, ...]:
    """Each joint's arm inertia (kg m^2) at :data:`SCALING_POSE`, from the rigid model."""
    import mujoco

    xml = _mjcf(pen_length_m=pen_length_m, tool_mass_kg=tool_mass_kg, torque=(1, 1, 1),
                friction=(0, 0, 0), damping=(0, 0, 0), flexible=False, flex=None, dt=0.001)
    m = mujoco.MjModel.from_xml_string(xml)
    d = mujoco.MjData(m)
    d.qpos[:3] = SCALING_POSE
    mujoco.mj_forward(m, d)
    M = np.zeros((m.nv, m.nv))
    full_mass_matrix(m, d, M)
    return tuple(float(x) for x in np.diag(M))


def irb2000_arm(*, board: Whiteboard | None = Whiteboard(), flexible: bool = False,
                pen_length_m: float = 0.12, tool_mass_kg: float = 0.3, physics_dt: float = 0.001,
                joint_friction_Nm=(0.5, 0.5, 0.2), torque_limit_Nm=(400.0, 400.0, 200.0),
                name: str | None = None) -> Arm:
    """The three-joint IRB2000-like arm with a pen on an F/T sensor, facing ``board``.

    Parameters
    ----------
    board : Whiteboard or None
        The board in the model (None: the arm alone).  Refused when its 10 cm
        drawing circle leaves the arm's workspace (the message names the reach).
    flexible : bool
        Each joint the two-mass joint of (4.7) (see the module docstring).
    pen_length_m : float
        From the F/T sensor's origin to the pen tip (the tool site), along the pen (m).
    tool_mass_kg : float
        What the sensor carries (holder and pen); its centre of gravity is on the
        pen's axis at 0.4 ``pen_length_m`` from the sensor.
    physics_dt : float
        MuJoCo's step (s).
    joint_friction_Nm : float or (3,)
        Coulomb friction of each joint (N m; on the motor side when flexible).
    torque_limit_Nm : float or (3,)
        The motors' limits (N m).
    name : str, optional

    Returns
    -------
    Arm
        Joints ``joint1..3`` (link side), ``motor_joints`` ``joint1_motor..`` when
        flexible; tool site ``tool_site``, sensor site ``ft_sensor``; ``home`` the pen
        tip 2 cm before the board's centre (the default board's when ``board`` is
        None).  Viscous joint damping is :func:`forcekit.models.irb2000_joint1`'s
        ``D1 + D2`` scaled as for the flexible joint.

    References
    ----------
    Henriksson 2000, eq. (4.7), Figs 5.6-5.8; Spong 1987; Todorov et al. 2012.
    """
    if not isinstance(flexible, bool):
        raise ParameterError(f"flexible = {flexible!r}: expected True or False")
    L = v.positive("pen_length_m", pen_length_m)
    if L > 0.5:
        raise ParameterError(f"pen_length_m = {L!r}: expected a pen of at most 0.5 m")
    mt = v.positive("tool_mass_kg", tool_mass_kg)
    v.positive("physics_dt", physics_dt)
    friction = _triple("joint_friction_Nm", joint_friction_Nm)
    torque = _triple("torque_limit_Nm", torque_limit_Nm)
    if min(torque) <= 0:
        raise ParameterError(f"torque_limit_Nm = {torque_limit_Nm!r}: expected positive limits (N m)")
    if board is not None and not isinstance(board, Whiteboard):
        raise ParameterError(f"board = {board!r}: expected a Whiteboard or None")
    flex = flexible_joint_parameters(_link_inertia(L, mt))
    rigid_damping = tuple(f[3] + f[4] for f in flex)
    common = dict(pen_length_m=L, tool_mass_kg=mt, torque=torque, friction=friction,
                  damping=rigid_damping, flex=flex, dt=physics_dt)
    name = name or ("irb2000-flexible" if flexible else "irb2000")
    rigid = Arm.from_xml(_mjcf(flexible=False, **common), joints=_JOINTS, tool_site=TOOL_SITE,
                         sensor_site=SENSOR_SITE, torque_limit=torque, physics_dt=physics_dt,
                         name=name)
    target_board = board if board is not None else Whiteboard()
    _check_workspace(target_board, L)
    home = _home(rigid, target_board)
    rigid = Arm(xml=rigid.xml, joints=rigid.joints, tool_site=rigid.tool_site,
                sensor_site=rigid.sensor_site, torque_limits=rigid.torque_limits,
                physics_dt=physics_dt, name=name, home_q=tuple(home))
    if flexible:
        arm = Arm.from_xml(_mjcf(flexible=True, **common), joints=_JOINTS,
                           motor_joints=tuple(j + "_motor" for j in _JOINTS), tool_site=TOOL_SITE,
                           sensor_site=SENSOR_SITE, torque_limit=torque, physics_dt=physics_dt,
                           name=name, home=home)
        arm = Arm(xml=arm.xml, joints=arm.joints, tool_site=arm.tool_site, sensor_site=arm.sensor_site,
                  torque_limits=arm.torque_limits, physics_dt=physics_dt,
                  motor_joints=arm.motor_joints, name=name, home_q=tuple(home), rigid_xml=rigid.xml)
    else:
        arm = rigid
    return arm if board is None else arm.with_board(board)


def _check_workspace(board: Whiteboard, pen_length_m: float, radius_m: float = 0.05,
                     margin_m: float = 0.05) -> None:
    """The drawing circle must keep the wrist within the shoulder's reach, with a margin
    from the stretched and the folded singularities."""
    h, l2, l3 = (IRB2000_GEOMETRY[k] for k in ("shoulder_height_m", "upper_arm_m", "forearm_m"))
    outer, inner = l2 + l3 - margin_m, abs(l2 - l3) + margin_m
    for p in np.vstack([board.surface_point, board.circle(radius_m, 32)]):
        rho2 = p[0] ** 2 + p[1] ** 2 - pen_length_m ** 2
        if rho2 <= 0:
            raise ParameterError(f"board = {board!r}: its drawing circle passes within the pen's "
                                 f"length ({pen_length_m} m) of joint 1's axis; expected a board "
                                 "farther out")
        s = math.hypot(math.sqrt(rho2), p[2] - h)
        if not inner < s < outer:
            raise ParameterError(
                f"board = {board!r}: a point of its 10 cm drawing circle needs the wrist "
                f"{s:.3f} m from the shoulder; the arm's reach is {l2 + l3:.2f} m (expected "
                f"between {inner:.2f} and {outer:.2f} m, away from the stretched and folded poses)")


def _home(rigid: Arm, board: Whiteboard) -> np.ndarray:
    """The pen tip :data:`HOME_STANDOFF_M` before the board's centre, elbow up."""
    target = board.surface_point - HOME_STANDOFF_M * board.push_direction
    kin = rigid.kinematics()
    return kin.solve_position(target, np.array(SCALING_POSE))
