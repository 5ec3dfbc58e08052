"""``forcekit arm``: what forcekit reads in an arm's description file (MJCF or URDF)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated, Optional

import typer
from rich.markup import escape
from rich.table import Table

from ._base import _console, _errors_exit_2, _fmt, _plain, app, flags_named

#: Names of the shipped arms ``forcekit arm`` takes instead of a file.
SHIPPED = ("irb2000", "irb2000-flexible")


def _load(description: str, *, torque_limit, tool_site, sensor_site):
    from ..multibody import Arm, irb2000_arm

    path = Path(description)
    if not path.exists() and description in SHIPPED:
        return irb2000_arm(flexible=description.endswith("flexible"))
    return Arm.from_file(path, torque_limit=torque_limit, tool_site=tool_site,
                         sensor_site=sensor_site)


def arm_record(arm, source: str) -> dict:
    """The description as plain data: joints, bodies, sites, actuators, limits, reach."""
    import mujoco

    m = arm.model
    joints = []
    kinds = {mujoco.mjtJoint.mjJNT_HINGE: "hinge", mujoco.mjtJoint.mjJNT_SLIDE: "slide",
             mujoco.mjtJoint.mjJNT_BALL: "ball", mujoco.mjtJoint.mjJNT_FREE: "free"}
    for i, name in enumerate(arm.joint_names):
        limited = bool(m.jnt_limited[i])
        joints.append({"name": name, "type": kinds.get(int(m.jnt_type[i]), str(m.jnt_type[i])),
                       "actuated": name in arm.joints,
                       "motor_side": arm.motor_joints is not None and name in arm.motor_joints,
                       "range": [float(x) for x in m.jnt_range[i]] if limited else None})
    return {"name": arm.name, "source": source, "joints": joints,
            "actuated_joints": list(arm.joints),
            "motor_joints": None if arm.motor_joints is None else list(arm.motor_joints),
            "bodies": list(arm.body_names), "sites": list(arm.site_names),
            "actuators": list(arm.actuator_names), "torque_limits_Nm": list(arm.torque_limits),
            "tool_site": arm.tool_site, "sensor_site": arm.sensor_site,
            "tool_mass_kg": arm.tool_mass_kg, "reach_m": arm.reach_m,
            "physics_dt_s": arm.physics_dt, "home_rad": arm.home.tolist(),
            "board": None if arm.board is None else {
                "tilt_deg": arm.board.tilt_deg, "distance_m": arm.board.distance_m,
                "stiffness_N_per_m": arm.board.stiffness_N_per_m}}


@app.command("arm")
def arm_command(
    description: Annotated[str, typer.Argument(
        metavar="FILE", help="An MJCF (.xml) or URDF (.urdf) description, or a shipped arm: "
                             + ", ".join(SHIPPED) + ".")],
    torque_limit: Annotated[Optional[float], typer.Option(
        "--torque-limit", metavar="NM", help="Motor limit of every actuated joint (N m), for a "
                                             "description that gives none.")] = None,
    tool_site: Annotated[Optional[str], typer.Option(
        "--tool-site", metavar="SITE", help="The tool site (default: one added at the last body).")] = None,
    sensor_site: Annotated[Optional[str], typer.Option(
        "--sensor-site", metavar="SITE",
        help="The F/T sensor site (default: the tool site's body origin).")] = None,
    as_json: Annotated[bool, typer.Option("--json", help="Print one JSON object on stdout.")] = False,
) -> None:
    """Load an arm's description and show what forcekit drives in it.

    Prints its joints (actuated ones marked), bodies, sites, actuators (forcekit
    adds a torque motor on each actuated joint), torque limits and reach.  A file
    that does not parse exits 2 naming the file and line.
    """
    with _errors_exit_2(), flags_named({"torque_limit": "--torque-limit"}):
        arm = _load(description, torque_limit=torque_limit, tool_site=tool_site,
                    sensor_site=sensor_site)
        record = arm_record(arm, description)
    if as_json:
        typer.echo(json.dumps(_plain(record), allow_nan=False))
        return
    console = _console()
    table = Table("joint", "type", "actuated", "range (rad)", "torque limit (N m)",
                  title=f"arm {escape(arm.name)} ({escape(description)})")
    limits = dict(zip(arm.joints, arm.torque_limits))
    for j in record["joints"]:
        rng = "-" if j["range"] is None else f"{j['range'][0]:.4g} .. {j['range'][1]:.4g}"
        actuated = "yes" if j["actuated"] else ("motor side" if j["motor_side"] else "")
        table.add_row(escape(j["name"]), j["type"], actuated, rng, _fmt(limits.get(j["name"])))
    console.print(table)
    console.print(f"bodies: {escape(', '.join(record['bodies']))}")
    console.print(f"sites: {escape(', '.join(record['sites']))} (tool {escape(arm.tool_site)}, "
                  f"F/T sensor {escape(arm.sensor_site)})")
    console.print(f"actuators: {escape(', '.join(record['actuators']))}")
    console.print(f"reach: {arm.reach_m:.4g} m from the first joint; tool load "
                  f"{arm.tool_mass_kg:.4g} kg; physics step {arm.physics_dt:g} s")
