"""What every robot in ROBOTS must satisfy for the tasks and their symmetry:
a shipped MJCF that is its module's output, a left side that is the mirror of
the right, contacts with the terrain only, and a stable default stance."""

import importlib

import mujoco
import numpy as np
import pytest

from skoop.robots import ROBOTS

from .scene import model

ROBOT_SPECS = list(ROBOTS.values())
FLIP = np.diag([1.0, -1.0, 1.0])


def inertia_tensor(m: mujoco.MjModel, body: int) -> np.ndarray:
    rot = np.zeros(9)
    mujoco.mju_quat2Mat(rot, m.body_iquat[body])
    rot = rot.reshape(3, 3)
    return rot @ np.diag(m.body_inertia[body]) @ rot.T


@pytest.mark.parametrize("robot", ROBOT_SPECS, ids=lambda r: r.name)
def test_shipped_mjcf_is_the_generated_one(robot):
    module = importlib.import_module(f"skoop.robots.{robot.name}")
    assert robot.mjcf.name == f"{robot.name}.xml"
    assert robot.mjcf.read_text() == module.mjcf(), "run scripts/generate-robot-mjcf"


@pytest.mark.parametrize("robot", ROBOT_SPECS, ids=lambda r: r.name)
def test_left_and_right_are_mirror_images(robot):
    m = model(robot)
    for left, right in [("FL", "FR"), ("RL", "RR")]:
        for link in robot.links:
            a, b = m.body(f"{left}_{link}"), m.body(f"{right}_{link}")
            np.testing.assert_array_equal(FLIP @ a.pos, b.pos)
            np.testing.assert_array_equal(FLIP @ a.ipos, b.ipos)
            np.testing.assert_allclose(FLIP @ inertia_tensor(m, a.id) @ FLIP, inertia_tensor(m, b.id), atol=1e-15)
            assert a.mass == b.mass
            geoms_a = [g for g in range(m.ngeom) if m.geom_bodyid[g] == a.id]
            geoms_b = [g for g in range(m.ngeom) if m.geom_bodyid[g] == b.id]
            assert len(geoms_a) == len(geoms_b)
            for ga, gb in zip(geoms_a, geoms_b, strict=True):
                np.testing.assert_allclose(FLIP @ m.geom_pos[ga], m.geom_pos[gb], atol=1e-15)
                np.testing.assert_array_equal(m.geom_size[ga], m.geom_size[gb])
    # the trunk is its own mirror image
    base = m.body(robot.base_body).id
    np.testing.assert_array_equal(FLIP @ m.body_ipos[base], m.body_ipos[base])
    np.testing.assert_allclose(FLIP @ inertia_tensor(m, base) @ FLIP, inertia_tensor(m, base), atol=1e-15)


@pytest.mark.parametrize("robot", ROBOT_SPECS, ids=lambda r: r.name)
def test_only_robot_terrain_contacts(robot):
    m = model(robot)
    geoms = [g for g in range(m.ngeom) if m.geom_bodyid[g] != 0]
    for i in geoms:
        for j in geoms:
            assert not (m.geom_contype[i] & m.geom_conaffinity[j]), "robot geoms must not collide with each other"
        assert m.geom_contype[0] & m.geom_conaffinity[i] or m.geom_contype[i] & m.geom_conaffinity[0]


@pytest.mark.parametrize("robot", ROBOT_SPECS, ids=lambda r: r.name)
def test_default_and_sitting_poses_are_inside_the_joint_ranges(robot):
    m = model(robot)
    lo, hi = m.jnt_range[1 : 1 + robot.num_joints].T
    margin = np.radians(5)  # the joint-limit termination's margin
    for pose in (robot.default_pose, robot.sit_pose):
        q = robot.pose(pose)
        assert np.all(q > lo + margin) and np.all(q < hi - margin), pose


@pytest.mark.parametrize("robot", ROBOT_SPECS, ids=lambda r: r.name)
def test_torque_limits_match_the_actuators(robot):
    m = model(robot)
    np.testing.assert_array_equal(m.actuator_forcerange[:, 1], robot.joint_torque_limits)
    np.testing.assert_array_equal(m.actuator_forcerange[:, 0], -robot.joint_torque_limits)
    assert np.all(m.actuator_gainprm[:, 0] == robot.kp) and np.all(m.actuator_biasprm[:, 2] == -robot.kd)


#: per robot: start height (m), where the base settles (m), the least cos of its tilt, and
#: physics steps to settle (the Go2's Kp 20 lets its 15 kg trunk sag and tilt a little)
STANCES = {
    "cyberdog2": (0.27, (0.22, 0.28), 0.99, 400),
    "go2": (0.35, (0.15, 0.3), 0.98, 600),
}


@pytest.mark.parametrize("robot", ROBOT_SPECS, ids=lambda r: r.name)
def test_it_stands_in_the_default_pose(robot):
    start, (low, high), level, steps = STANCES[robot.name]
    m = model(robot)
    d = mujoco.MjData(m)
    q = robot.pose(robot.default_pose)
    d.qpos[:7] = [0, 0, start, 1, 0, 0, 0]
    d.qpos[7:] = q
    d.ctrl[:] = q
    for _ in range(steps):
        mujoco.mj_step(m, d)
    assert low < d.qpos[2] < high
    up = np.zeros(9)
    mujoco.mju_quat2Mat(up, d.qpos[3:7])
    assert up[8] > level, "the base stays level"
    assert np.abs(d.qvel).max() < 0.05, "and comes to rest"
