"""A robot's model on a ground plane, for the robot tests."""

import mujoco

from skoop.robots import RobotSpec


def model(robot: RobotSpec) -> mujoco.MjModel:
    spec = robot.spec()
    spec.worldbody.add_geom(type=mujoco.mjtGeom.mjGEOM_PLANE, size=[0, 0, 0.05], contype=1, conaffinity=2)
    return spec.compile()
