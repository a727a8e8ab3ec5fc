"""LeggedConfig.rear_toe_length: the rear feet's spheres become toes, a change
of the robot that the paper's presets leave off."""

import dataclasses
from pathlib import Path

import mujoco
import numpy as np
import pytest

from skoop.envs import TASKS, make_task, task_config
from skoop.envs.symmetry_check import check_symmetry
from skoop.rl.config import apply_overrides, default_config, preset_overrides
from skoop.robots import ROBOTS, get_robot

from .test_symmetry_check import check_cfg

ROOT = Path(__file__).resolve().parents[2]


def task_with_toes(name="stand-dance", length=0.08, n=4, robot="cyberdog2", **env):
    cfg = dataclasses.replace(task_config(name), num_envs=n, rear_toe_length=length, **env)
    return make_task(name, cfg, robot)


def toe_ends(model, geom):
    """The two end centres of a capsule geom, in its body's frame."""
    rot = np.zeros(9)
    mujoco.mju_quat2Mat(rot, model.geom_quat[geom])
    axis = rot.reshape(3, 3)[:, 2] * model.geom_size[geom, 1]
    return model.geom_pos[geom] - axis, model.geom_pos[geom] + axis


@pytest.mark.parametrize("robot", sorted(ROBOTS))
def test_each_rear_foot_gets_a_toe_along_its_x_axis_and_the_front_feet_keep_spheres(robot):
    spec = get_robot(robot)
    plain = task_with_toes(length=0.0, robot=robot).model
    toes = task_with_toes(length=0.08, robot=robot).model
    for leg in spec.legs:
        g = toes.geom(f"{leg}_foot").id
        assert toes.geom_size[g, 0] == pytest.approx(spec.foot_radius)
        if leg in spec.rear_legs:
            assert toes.geom_type[g] == mujoco.mjtGeom.mjGEOM_CAPSULE
            ends = sorted(toe_ends(toes, g), key=lambda p: p[0])
            np.testing.assert_allclose(ends[0], 0.0, atol=1e-12)  # from the foot's centre
            np.testing.assert_allclose(ends[1], [0.08, 0.0, 0.0], atol=1e-12)  # to 8 cm ahead
        else:
            assert toes.geom_type[g] == mujoco.mjtGeom.mjGEOM_SPHERE
    # the shape of the contact changes, not the masses nor the inertias
    np.testing.assert_array_equal(toes.body_mass, plain.body_mass)
    np.testing.assert_array_equal(toes.body_inertia, plain.body_inertia)


@pytest.mark.parametrize("robot", sorted(ROBOTS))
def test_with_a_width_the_toe_is_a_flat_sole_beside_the_sphere(robot):
    spec = get_robot(robot)
    model = task_with_toes(length=0.08, robot=robot, rear_toe_width=0.06).model
    r = spec.foot_radius
    for leg in spec.rear_legs:
        foot, sole = model.geom(f"{leg}_foot"), model.geom(f"{leg}_sole")
        assert foot.type == mujoco.mjtGeom.mjGEOM_SPHERE and sole.type == mujoco.mjtGeom.mjGEOM_BOX
        assert sole.bodyid == foot.bodyid
        np.testing.assert_allclose(sole.quat, [1, 0, 0, 0])
        # x from the foot's centre to 8 cm ahead, 6 cm wide, its bottom flush with the sphere's
        np.testing.assert_allclose(sole.pos - sole.size * [1, 0, 1], [0.0, 0.0, -r], atol=1e-12)
        np.testing.assert_allclose(sole.pos + sole.size, [0.08, 0.03, r], atol=1e-12)
        for key in ("contype", "conaffinity", "condim", "friction", "solref", "solimp"):
            np.testing.assert_array_equal(getattr(sole, key), getattr(foot, key), err_msg=key)
    for leg in spec.front_legs:
        assert f"{leg}_sole" not in [model.geom(i).name for i in range(model.ngeom)]


def test_the_toes_are_clear_of_the_ground_in_the_four_legged_start():
    """A heel would reach into the ground where the episodes start; the toe
    points up, so the start's contacts are those of the spheres (the reason for a toe)."""
    task = task_with_toes(n=8)
    data = mujoco.MjData(task.model)
    floor = task.model.geom("floor").id
    for env in range(task.num_envs):
        data.qpos[:] = task.sim.qpos[env]
        mujoco.mj_kinematics(task.model, data)
        for leg in task.robot.rear_legs:
            body = task.model.body(f"{leg}_foot").id
            tip = data.xpos[body] + data.xmat[body].reshape(3, 3) @ [0.08, 0.0, 0.0]
            assert tip[2] > data.xpos[body][2] + 0.03, (env, leg)
            gap = mujoco.mj_geomDistance(task.model, data, task.model.geom(f"{leg}_foot").id, floor, 1.0, None)
            sphere_gap = data.xpos[body][2] - task.robot.foot_radius  # the plain foot's, on the flat floor
            assert gap == pytest.approx(sphere_gap, abs=1e-6), (env, leg)


@pytest.mark.parametrize("width", [0.0, 0.06])
@pytest.mark.parametrize("task", sorted(TASKS))
def test_the_task_with_toes_keeps_its_symmetry(task, width):
    cfg = dataclasses.replace(check_cfg(task), rear_toe_length=0.08, rear_toe_width=width)
    report = check_symmetry(task, task=make_task(task, cfg), steps=8)
    assert report.ok(1e-10), report.table(1e-10)


def test_the_flat_soles_are_clear_of_the_ground_in_the_four_legged_start():
    task = task_with_toes(n=8, rear_toe_width=0.06)
    data = mujoco.MjData(task.model)
    for env in range(task.num_envs):
        data.qpos[:] = task.sim.qpos[env]
        mujoco.mj_kinematics(task.model, data)
        for leg in task.robot.rear_legs:
            body, sole = task.model.body(f"{leg}_foot").id, task.model.geom(f"{leg}_sole").id
            signs = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)])
            corners = signs * task.model.geom_size[sole]
            world = data.geom_xpos[sole] + corners @ data.geom_xmat[sole].reshape(3, 3).T
            sphere_bottom = data.xpos[body][2] - task.robot.foot_radius
            assert world[:, 2].min() > sphere_bottom, (env, leg)


@pytest.mark.parametrize(("length", "width"), [(-0.01, 0.0), (0.08, -0.01), (0.0, 0.06)])
def test_a_bad_toe_is_refused_by_name(length, width):
    with pytest.raises(ValueError, match="rear_toe_"):
        task_with_toes(length=length, rear_toe_width=width)


@pytest.mark.parametrize("task", sorted(TASKS))
def test_the_paper_keeps_point_feet(task):
    assert task_config(task).rear_toe_length == 0.0
    preset = ROOT / "configs" / "paper" / f"{task}.yaml"
    if preset.exists():
        cfg = apply_overrides(default_config(task), preset_overrides(preset))
        assert cfg.env.rear_toe_length == 0.0
