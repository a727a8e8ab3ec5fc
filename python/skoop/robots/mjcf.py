"""Text pieces every robot module writes into its MJCF: number formatting, the
collision defaults, and the actuator and sensor blocks that RobotSpec.check
asks for."""

from __future__ import annotations

from collections.abc import Mapping

from skoop.robots.spec import RobotSpec


def num(x: float) -> str:
    s = f"{x:.6g}"
    return "0" if s in ("-0", "0") else s


def vec(*xs: float) -> str:
    return " ".join(num(x) for x in xs)


def collision_defaults(foot_radius: float, rgba: str) -> str:
    """The default classes of the robot's geoms: "collision" touches the terrain
    only (contype 2, conaffinity 1; terrain and doors use 1 and 2, so robot
    geoms never collide with each other), and its "foot" sphere."""
    return f"""    <default class="collision">
      <geom contype="2" conaffinity="1" condim="3" friction="1 0.005 0.0001" rgba="{rgba}"/>
      <default class="foot">
        <geom type="sphere" size="{num(foot_radius)}" rgba="0.1 0.1 0.1 1"/>
      </default>
    </default>"""


def actuators(robot: RobotSpec, classes: Mapping[str, str] | None = None) -> str:
    """One position actuator per leg joint, in joint order; `classes` names a
    default class by joint kind (e.g. for per-joint torque limits)."""
    lines = []
    for leg in robot.legs:
        for kind in robot.joint_kinds:
            cls = f' class="{classes[kind]}"' if classes else ""
            lines.append(f'    <position name="{leg}_{kind}" joint="{leg}_{kind}"{cls}/>')
    return "\n".join(lines)


def sensors(robot: RobotSpec) -> str:
    """A contact sensor per contact body, then position and velocities of each foot site."""
    contacts = [
        f'    <contact name="contact_{b}" body1="{b}" data="found force" reduce="netforce" num="1"/>'
        for b in robot.contact_bodies
    ]
    feet = [
        f'    <{kind} name="{leg}_foot_{kind[5:]}" objtype="site" objname="{leg}_foot"/>'
        for leg in robot.legs
        for kind in ("framepos", "framelinvel", "frameangvel")
    ]
    return "\n".join(contacts + feet)
