"""Arms from description files: any MJCF, or URDF through MuJoCo's importer.

:meth:`Arm.from_file` reads a description, picks the actuated joints (all hinge
and slide joints in chain order unless named), and edits it with ``mujoco.MjSpec``
so that forcekit can drive it: a torque motor on each actuated joint (``torque_limit``
N m, or the limit the description gives), a tool site (at the last body unless
named), a six-axis force/torque sensor (MuJoCo ``force`` and ``torque`` sensors at
the sensor site; by default the tool site's body origin), the physics step and the
gravity of the conventions (z up, 9.81 m/s^2).  The edited model is kept as MJCF
text (:attr:`Arm.xml`), so an :class:`Arm` is a plain value that compiles anywhere.

References
----------
E. Todorov, T. Erez, Y. Tassa, "MuJoCo: A physics engine for model-based
control", IROS 2012; the MJCF and URDF formats and ``mujoco.MjSpec`` in MuJoCo's
documentation.
"""

from __future__ import annotations

import functools
import math
import os
import re
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from .._core import validate as v
from .._core.errors import DescriptionError, ParameterError
from ._whiteboard import BOARD_BODY, Whiteboard

__all__ = ["Arm", "TOOL_SITE", "SENSOR_SITE", "FORCE_SENSOR", "TORQUE_SENSOR", "TIP_GEOM",
           "MOTOR_PREFIX", "parse_spec"]

#: Names of what :class:`Arm` adds when the description lacks it.
TOOL_SITE, SENSOR_SITE = "tool_site", "ft_sensor"
FORCE_SENSOR, TORQUE_SENSOR = "ft_force", "ft_torque"
TIP_GEOM = "tool_tip"
MOTOR_PREFIX = "motor_"
#: Radius (m) of the tip sphere added at the tool site for contact with a board.
DEFAULT_TIP_RADIUS = 0.005
GRAVITY = (0.0, 0.0, -9.81)

_LINE = re.compile(r"(?:[Ll]ine(?: number)?[ =:]*)(\d+)")


def _mujoco():
    import mujoco
    return mujoco


def _description_error(exc: Exception, where: str, path: str | None) -> DescriptionError:
    """MuJoCo's parser message as a DescriptionError naming the file and the line."""
    text = " ".join(str(exc).split())
    match = _LINE.search(str(exc))
    line = int(match.group(1)) if match else None
    at = f"{where}, line {line}" if line is not None else where
    return DescriptionError(f"{at}: the description does not parse: {text}", path=path, line=line)


def parse_spec(text: str | None = None, *, path: str | Path | None = None):
    """A ``mujoco.MjSpec`` of an MJCF or URDF text or file; DescriptionError naming the line."""
    mj = _mujoco()
    where = str(path) if path is not None else "<description>"
    try:
        if path is not None:
            return mj.MjSpec.from_file(str(path))
        return mj.MjSpec.from_string(text)
    except (ValueError, mj.FatalError) as exc:
        raise _description_error(exc, where, None if path is None else str(path)) from None


def _compile(spec, where: str, path: str | None):
    mj = _mujoco()
    try:
        return spec.compile()
    except (ValueError, mj.FatalError) as exc:
        raise _description_error(exc, where, path) from None


def _absolute_asset_dirs(spec, base: Path | None) -> None:
    """Mesh and texture folders made absolute, so that the edited MJCF compiles anywhere."""
    if base is None:
        return
    for attr in ("meshdir", "texturedir"):
        folder = getattr(spec, attr) or ""
        if not os.path.isabs(folder):
            setattr(spec, attr, str((base / folder).resolve()) + os.sep)


def _names(items) -> list[str]:
    return [x.name for x in items if x.name]


def _unknown(kind: str, name: str, present) -> ParameterError:
    shown = ", ".join(repr(p) for p in present) or "none"
    return ParameterError(f"{kind} {name!r}: not in the description; the {kind}s present are {shown}")


def _torque_limits(torque_limit, joints, spec, removed: dict[str, float]) -> tuple[float, ...]:
    n = len(joints)
    if torque_limit is not None:
        arr = np.atleast_1d(np.asarray(torque_limit, dtype=float))
        if arr.shape not in ((1,), (n,)) or not np.all(np.isfinite(arr)) or np.any(arr <= 0):
            raise ParameterError(f"torque_limit = {torque_limit!r}: expected one positive value (N m) "
                                 f"or one per actuated joint ({n})")
        return tuple(float(x) for x in np.broadcast_to(arr, (n,)))
    limits = []
    for name in joints:
        lim = removed.get(name, math.nan)
        if not math.isfinite(lim):
            lo, hi = spec.joint(name).actfrcrange
            lim = min(abs(lo), abs(hi)) if hi > lo else math.nan
        if not (math.isfinite(lim) and lim > 0):
            raise ParameterError(f"joint {name!r}: the description gives no torque limit; expected "
                                 "torque_limit = one value (N m) or one per actuated joint")
        limits.append(float(lim))
    return tuple(limits)


def _edit(spec, *, joints, motor_joints, tool_site, sensor_site, torque_limit, physics_dt,
          where, path):
    """Actuators, tool site, F/T sensor, step and gravity: returns (joints, tool, sensor, limits)."""
    mj = _mujoco()
    present = [j.name for j in spec.joints
               if j.type in (mj.mjtJoint.mjJNT_HINGE, mj.mjtJoint.mjJNT_SLIDE) and j.name]
    if joints is None:
        joints = [j for j in present if j != "whiteboard_spring"
                  and (motor_joints is None or j not in motor_joints)]
    joints = tuple(str(j) for j in joints)
    if not joints:
        raise ParameterError(f"{where}: no hinge or slide joint to actuate; the joints present are "
                             f"{', '.join(_names(spec.joints)) or 'none'}")
    for j in joints + tuple(motor_joints or ()):
        if j not in present:
            raise _unknown("joint", j, present)
    if motor_joints is not None and len(motor_joints) != len(joints):
        raise ParameterError(f"motor_joints = {motor_joints!r}: expected one per actuated joint ({len(joints)})")
    driven = tuple(motor_joints) if motor_joints is not None else joints

    # motors: what acts on the driven joints is replaced by a plain torque motor
    removed: dict[str, float] = {}
    for act in list(spec.actuators):
        if act.trntype == mj.mjtTrn.mjTRN_JOINT and act.target in driven:
            arm_joint = joints[driven.index(act.target)]
            gear = abs(float(act.gear[0])) or 1.0
            lim = math.nan
            if act.forcelimited == mj.mjtLimited.mjLIMITED_TRUE or act.forcerange[1] > act.forcerange[0]:
                lim = min(abs(act.forcerange[0]), abs(act.forcerange[1]))
            if not math.isfinite(lim) and act.ctrlrange[1] > act.ctrlrange[0]:
                lim = gear * min(abs(act.ctrlrange[0]), abs(act.ctrlrange[1]))
            if math.isfinite(lim) and lim > 0:
                removed[arm_joint] = lim
            spec.delete(act)
    limits = _torque_limits(torque_limit, joints, spec, removed)
    for j, d, lim in zip(joints, driven, limits):
        spec.add_actuator(name=MOTOR_PREFIX + j, target=d, trntype=mj.mjtTrn.mjTRN_JOINT,
                          ctrllimited=mj.mjtLimited.mjLIMITED_TRUE, ctrlrange=[-lim, lim],
                          gear=[1, 0, 0, 0, 0, 0])

    sites = _names(spec.sites)
    if tool_site is None:
        if TOOL_SITE in sites:
            tool_site = TOOL_SITE
        else:
            body = spec.joint(joints[-1]).parent
            while True:                      # the chain's last body: follow the first child
                children = [b for b in body.bodies if b.name != BOARD_BODY]
                if not children:
                    break
                body = children[0]
            body.add_site(name=TOOL_SITE, size=[0.01, 0, 0])
            tool_site = TOOL_SITE
    elif tool_site not in sites:
        raise _unknown("site", tool_site, sites)
    sites = _names(spec.sites)
    if sensor_site is None:
        if SENSOR_SITE in sites:
            sensor_site = SENSOR_SITE
        else:
            spec.site(tool_site).parent.add_site(name=SENSOR_SITE, size=[0.01, 0, 0])
            sensor_site = SENSOR_SITE
    elif sensor_site not in sites:
        raise _unknown("site", sensor_site, sites)
    have = {(s.type, s.objname) for s in spec.sensors}
    for kind, name in ((mj.mjtSensor.mjSENS_FORCE, FORCE_SENSOR), (mj.mjtSensor.mjSENS_TORQUE, TORQUE_SENSOR)):
        if (kind, sensor_site) not in have:
            if spec.sensor(name) is not None:
                raise ParameterError(f"{where}: a sensor named {name!r} exists on another site; "
                                     f"expected it on the F/T sensor site {sensor_site!r}")
            spec.add_sensor(name=name, type=kind, objtype=mj.mjtObj.mjOBJ_SITE, objname=sensor_site)

    spec.option.timestep = physics_dt
    spec.option.gravity = list(GRAVITY)
    spec.option.integrator = mj.mjtIntegrator.mjINT_IMPLICITFAST
    return joints, tool_site, sensor_site, limits


@dataclass(frozen=True, eq=False)
class Arm:
    """An arm forcekit can drive: an edited MuJoCo description and what to read in it.

    Build one with :meth:`from_file` / :meth:`from_xml` (any MJCF or URDF) or
    :func:`~forcekit.multibody.irb2000_arm` (the shipped three-joint arm).

    Attributes
    ----------
    xml : str
        The edited MJCF (actuators, tool site, F/T sensor, board if any).
    joints : tuple of str
        The actuated joints, in chain order (the link-side joints of flexible ones).
    tool_site, sensor_site : str
        The tool site (the pen tip) and the F/T sensor site.
    torque_limits : tuple of float
        Each joint's torque limit (N m).
    physics_dt : float
        MuJoCo's time step (s).
    motor_joints : tuple of str or None
        For flexible joints: the motor-side joints the encoders read (and the motors
        drive); None for rigid joints.
    board : Whiteboard or None
        The board in the model, if any.
    name : str
    home_q : tuple of float or None
        The start pose (rad); None: the description's ``home`` keyframe, else its
        ``qpos0``.
    rigid_xml : str or None
        The controller's rigid copy when it is not this model minus the board
        (flexible arms).

    References
    ----------
    E. Todorov, T. Erez, Y. Tassa, "MuJoCo: A physics engine for model-based
    control", IROS 2012.
    """

    xml: str
    joints: tuple[str, ...]
    tool_site: str
    sensor_site: str
    torque_limits: tuple[float, ...]
    physics_dt: float = 0.001
    motor_joints: tuple[str, ...] | None = None
    board: Whiteboard | None = None
    name: str = "arm"
    home_q: tuple[float, ...] | None = None
    rigid_xml: str | None = field(default=None, repr=False)

    def __post_init__(self) -> None:
        v.positive("Arm.physics_dt", self.physics_dt)
        object.__setattr__(self, "joints", tuple(self.joints))
        object.__setattr__(self, "torque_limits", tuple(float(x) for x in self.torque_limits))
        if self.motor_joints is not None:
            object.__setattr__(self, "motor_joints", tuple(self.motor_joints))
        if len(self.torque_limits) != len(self.joints):
            raise ParameterError(f"Arm.torque_limits = {self.torque_limits!r}: expected one per joint "
                                 f"({len(self.joints)})")
        if self.board is not None and not isinstance(self.board, Whiteboard):
            raise ParameterError(f"Arm.board = {self.board!r}: expected a Whiteboard or None")
        if self.home_q is not None:
            h = np.asarray(self.home_q, dtype=float)
            if h.shape != (len(self.joints),) or not np.all(np.isfinite(h)):
                raise ParameterError(f"Arm.home_q = {self.home_q!r}: expected {len(self.joints)} finite "
                                     "joint angles (rad)")
            object.__setattr__(self, "home_q", tuple(float(x) for x in h))

    # --- construction ---------------------------------------------------------------
    @classmethod
    def from_file(cls, path, *, joints=None, tool_site=None, sensor_site=None, torque_limit=None,
                  physics_dt: float = 0.001, name: str | None = None, home=None) -> Arm:
        """An arm from an MJCF (``.xml``) or URDF (``.urdf``) file.

        Parameters
        ----------
        path : str or Path
            The description; meshes are found relative to it.
        joints : sequence of str, optional
            The actuated joints, in chain order (default: every hinge and slide joint).
        tool_site, sensor_site : str, optional
            Sites of the description; missing: a tool site at the chain's last body,
            the sensor at the tool site's body origin.
        torque_limit : float or sequence of float, optional
            Motor limits (N m), one or one per joint; default: the description's
            (actuator ranges, URDF ``effort``), else a ParameterError.
        physics_dt : float
            MuJoCo's step (s).
        name : str, optional
            Default: the file's stem.
        home : sequence of float, optional
            The start pose (rad).

        Raises
        ------
        DescriptionError
            The file does not parse (the message names the file and the line).
        ParameterError
            An unknown joint or site name (the message lists those present).
        """
        p = Path(path)
        if not p.is_file():
            raise DescriptionError(f"{p}: no such description file", path=str(p))
        spec = parse_spec(path=p)
        return cls._from_spec(spec, base=p.resolve().parent, where=str(p), path=str(p),
                              joints=joints, tool_site=tool_site, sensor_site=sensor_site,
                              torque_limit=torque_limit, physics_dt=physics_dt,
                              name=name or p.stem, home=home)

    @classmethod
    def from_xml(cls, text: str, *, base_dir=None, joints=None, tool_site=None, sensor_site=None,
                 torque_limit=None, physics_dt: float = 0.001, name: str | None = None,
                 home=None, motor_joints=None) -> Arm:
        """An arm from MJCF or URDF text; ``base_dir`` is where its meshes are found.

        The other parameters are those of :meth:`from_file`; ``motor_joints`` names
        the motor-side joints of flexible joints (the motors drive them).
        """
        if not isinstance(text, str):
            raise ParameterError(f"text = {type(text).__name__}: expected the description as a string")
        spec = parse_spec(text)
        return cls._from_spec(spec, base=None if base_dir is None else Path(base_dir).resolve(),
                              where="<description>", path=None, joints=joints, tool_site=tool_site,
                              sensor_site=sensor_site, torque_limit=torque_limit,
                              physics_dt=physics_dt, name=name or spec.modelname or "arm", home=home,
                              motor_joints=motor_joints)

    @classmethod
    def _from_spec(cls, spec, *, base, where, path, joints, tool_site, sensor_site, torque_limit,
                   physics_dt, name, home, motor_joints=None) -> Arm:
        v.positive("physics_dt", physics_dt)
        _compile(spec, where, path)          # the description itself must compile
        _absolute_asset_dirs(spec, base)
        joints, tool, sensor, limits = _edit(
            spec, joints=joints, motor_joints=motor_joints, tool_site=tool_site,
            sensor_site=sensor_site, torque_limit=torque_limit, physics_dt=physics_dt,
            where=where, path=path)
        _compile(spec, where, path)
        if home is None:
            key = next((k for k in spec.keys if k.name == "home"), None)
            if key is not None and len(key.qpos):
                model = spec.compile()
                mj = _mujoco()
                home = [key.qpos[model.jnt_qposadr[mj.mj_name2id(model, mj.mjtObj.mjOBJ_JOINT, j)]]
                        for j in joints]
        return cls(xml=spec.to_xml(), joints=joints, tool_site=tool, sensor_site=sensor,
                   torque_limits=limits, physics_dt=float(physics_dt),
                   motor_joints=None if motor_joints is None else tuple(motor_joints),
                   name=str(name), home_q=None if home is None else tuple(home))

    # --- the model ----------------------------------------------------------------------
    @functools.cached_property
    def model(self):
        """The compiled ``mujoco.MjModel`` (built once per arm)."""
        mj = _mujoco()
        try:
            return mj.MjModel.from_xml_string(self.xml)
        except ValueError as exc:
            raise _description_error(exc, f"Arm {self.name!r}", None) from None

    @property
    def n_joints(self) -> int:
        return len(self.joints)

    def _all(self, obj, count) -> tuple[str, ...]:
        mj = _mujoco()
        m = self.model
        return tuple(mj.mj_id2name(m, obj, i) or "" for i in range(count))

    @property
    def joint_names(self) -> tuple[str, ...]:
        """Every joint of the model."""
        return self._all(_mujoco().mjtObj.mjOBJ_JOINT, self.model.njnt)

    @property
    def body_names(self) -> tuple[str, ...]:
        """Every body of the model (``world`` first)."""
        return self._all(_mujoco().mjtObj.mjOBJ_BODY, self.model.nbody)

    @property
    def site_names(self) -> tuple[str, ...]:
        return self._all(_mujoco().mjtObj.mjOBJ_SITE, self.model.nsite)

    @property
    def actuator_names(self) -> tuple[str, ...]:
        return self._all(_mujoco().mjtObj.mjOBJ_ACTUATOR, self.model.nu)

    @property
    def actuators(self) -> tuple[str, ...]:
        """forcekit's motors, one per actuated joint, in joint order."""
        return tuple(MOTOR_PREFIX + j for j in self.joints)

    def body_id(self, name: str) -> int:
        """The id of a body; ParameterError listing the bodies present."""
        return self._id("body", name, self.body_names)

    def joint_id(self, name: str) -> int:
        return self._id("joint", name, self.joint_names)

    def site_id(self, name: str) -> int:
        return self._id("site", name, self.site_names)

    def _id(self, kind, name, present) -> int:
        if name not in present:
            raise _unknown(kind, name, present)
        return present.index(name)

    @property
    def home(self) -> np.ndarray:
        """Joint angles (n,) of the start pose (rad)."""
        if self.home_q is not None:
            return np.array(self.home_q)
        m = self.model
        return np.array([m.qpos0[m.jnt_qposadr[self.joint_id(j)]] for j in self.joints])

    @property
    def flexible(self) -> bool:
        return self.motor_joints is not None

    # --- the tool's nominal load, seen by the F/T sensor ---------------------------------
    def _tool_load(self):
        mj = _mujoco()
        m = self.rigid().model
        d = mj.MjData(m)
        mj.mj_kinematics(m, d)
        mj.mj_comPos(m, d)
        s = self.rigid().site_id(self.sensor_site)
        body = m.site_bodyid[s]
        R = d.site_xmat[s].reshape(3, 3)
        mass = float(m.body_subtreemass[body])
        cog = R.T @ (d.subtree_com[body] - d.site_xpos[s])
        t = self.rigid().site_id(self.tool_site)
        offset = R.T @ (d.site_xpos[t] - d.site_xpos[s])
        return mass, cog, offset

    @property
    def tool_mass_kg(self) -> float:
        """Mass (kg) the F/T sensor carries: the subtree beyond the sensor site."""
        return self._tool_load()[0]

    @property
    def tool_cog_m(self) -> np.ndarray:
        """That load's centre of gravity in the sensor frame (m)."""
        return self._tool_load()[1]

    @property
    def tool_offset_m(self) -> np.ndarray:
        """The tool site relative to the sensor site, in the sensor frame (m)."""
        return self._tool_load()[2]

    @functools.cached_property
    def reach_m(self) -> float:
        """An upper bound of the tool's distance from the first joint (m): the sum of the
        distances between successive joint anchors and on to the last body's origin, plus
        the farthest of the tool site and that body's geoms from its origin (``qpos0``)."""
        mj = _mujoco()
        m = self.rigid().model
        d = mj.MjData(m)
        mj.mj_kinematics(m, d)
        rigid = self.rigid()
        pts = [d.xanchor[rigid.joint_id(j)] for j in self.joints]
        site = rigid.site_id(self.tool_site)
        body = int(m.site_bodyid[site])
        origin = d.xpos[body]
        # beyond the last joint: the farthest of the tool site and the last body's geoms
        # (and of the bodies it carries), measured from that body's origin
        carried = {body}
        for b in range(body + 1, m.nbody):
            if int(m.body_parentid[b]) in carried:
                carried.add(b)
        tail = float(np.linalg.norm(d.site_xpos[site] - origin))
        for g in range(m.ngeom):
            if int(m.geom_bodyid[g]) in carried:
                tail = max(tail, float(np.linalg.norm(d.geom_xpos[g] - origin) + m.geom_rbound[g]))
        pts.append(origin)
        return float(sum(np.linalg.norm(b - a) for a, b in zip(pts[:-1], pts[1:])) + tail)

    @property
    def base_m(self) -> np.ndarray:
        """The first joint's anchor in the base frame at ``qpos0`` (m)."""
        mj = _mujoco()
        m = self.rigid().model
        d = mj.MjData(m)
        mj.mj_kinematics(m, d)
        return d.xanchor[self.rigid().joint_id(self.joints[0])].copy()

    # --- copies -------------------------------------------------------------------------
    def rigid(self) -> Arm:
        """The controller's model copy: the same arm with rigid joints and no board."""
        if self.rigid_xml is not None:
            return _rigid_cache(self)
        if self.board is None and self.motor_joints is None:
            return self
        if self.motor_joints is not None:
            raise ParameterError(f"Arm {self.name!r}: a flexible arm needs its rigid copy (rigid_xml)")
        return _rigid_cache(self)

    def kinematics(self):
        """A new :class:`~forcekit.multibody.ArmKinematics` on :meth:`rigid`."""
        from ._kinematics import ArmKinematics
        return ArmKinematics(self.rigid())

    def with_board(self, board: Whiteboard | None) -> Arm:
        """This arm facing ``board`` (replacing any board; None removes it).

        A tip sphere (radius 5 mm) is added at the tool site when the description has
        no geom named ``tool_tip``.  A board whose drawing centre lies beyond the
        arm's reach is refused (ParameterError naming the reach).
        """
        if board is not None and not isinstance(board, Whiteboard):
            raise ParameterError(f"board = {board!r}: expected a Whiteboard or None")
        spec = _spec_of(self.xml)
        old = spec.body(BOARD_BODY)
        if old is not None:
            spec.delete(old)
        if board is not None:
            check_reach(self, board)
            tip = spec.geom(TIP_GEOM)
            if tip is None:
                site = spec.site(self.tool_site)
                mj = _mujoco()
                tip = site.parent.add_geom(name=TIP_GEOM, type=mj.mjtGeom.mjGEOM_SPHERE,
                                           size=[DEFAULT_TIP_RADIUS, 0, 0], pos=list(site.pos),
                                           mass=1e-3, contype=2, conaffinity=0, condim=1)
            board.add_to(spec, float(tip.size[0]))
        rigid_xml = self.rigid_xml
        if rigid_xml is None and self.board is None and self.motor_joints is None:
            rigid_xml = None                 # this arm minus the board is its rigid copy
        return replace(self, xml=spec.to_xml(), board=board, rigid_xml=rigid_xml)


def _spec_of(xml: str):
    return parse_spec(xml)


@functools.lru_cache(maxsize=32)
def _rigid_of(xml: str, rigid_xml: str | None, joints, tool, sensor, limits, dt, name, home):
    if rigid_xml is None:
        spec = _spec_of(xml)
        board = spec.body(BOARD_BODY)
        if board is not None:
            spec.delete(board)
        rigid_xml = spec.to_xml()
    return Arm(xml=rigid_xml, joints=joints, tool_site=tool, sensor_site=sensor, torque_limits=limits,
               physics_dt=dt, name=name, home_q=home)


def _rigid_cache(arm: Arm) -> Arm:
    return _rigid_of(arm.xml, arm.rigid_xml, arm.joints, arm.tool_site, arm.sensor_site,
                     arm.torque_limits, arm.physics_dt, arm.name, arm.home_q)


def check_reach(arm: Arm, board: Whiteboard, radius_m: float = 0.05) -> None:
    """Refuse a board whose drawing circle (``radius_m`` around its centre) lies beyond the
    arm's reach from its first joint (ParameterError naming the reach)."""
    reach = arm.reach_m
    base = arm.base_m
    far = max(float(np.linalg.norm(p - base)) for p in board.circle(radius_m, 16))
    if far >= reach:
        raise ParameterError(
            f"board = {board!r}: its drawing circle reaches {far:.3f} m from the arm's first joint, "
            f"beyond the arm's reach of {reach:.3f} m; expected a board within reach")
