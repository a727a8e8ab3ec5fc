"""What evaluation reads from the tasks: episode outcomes, per-step metrics,
the success rule in the running door task, mirrored configurations, fixed
command turns and the simulator overrides."""

import dataclasses
import math

import mujoco
import numpy as np
import pytest

from skoop.envs import make_task, task_config
from skoop.envs.commands import CommandConfig, HeadingCommands
from skoop.envs.config import PhysicsConfig


def small(name, **kw):
    return dataclasses.replace(task_config(name), num_envs=4, **kw)


def test_outcomes_of_ending_episodes():
    task = make_task("stand-dance", small("stand-dance"))
    rng = np.random.default_rng(0)
    seen = 0
    for _ in range(60):
        _, _, done, _, _ = task.step(rng.uniform(-1, 1, (4, task.nj)))
        fin = task.finished
        assert fin["ids"].tolist() == np.flatnonzero(done).tolist()
        for k, v in fin.items():
            assert len(v) == len(fin["ids"]), k
        if len(fin["ids"]):
            seen += 1
            assert np.all(fin["length"] >= 1) and np.all(fin["mean_power"] >= 0)
            assert np.all(fin["mean_v_xy_sq_error"] >= 0) and np.all(fin["mean_w_z_sq_error"] >= 0)
            assert np.all(np.abs(fin["mass"] - 8.758) < 1.0)  # the robot's, with the randomised offsets
    assert seen > 0


def test_power_is_summed_over_the_episode():
    task = make_task(
        "stand-dance",
        small(
            "stand-dance", randomization=dataclasses.replace(task_config("stand-dance").randomization, enabled=False)
        ),
    )
    expected = np.zeros(4)
    for _ in range(5):
        task.step(np.zeros((4, task.nj)))
        expected += np.abs(task.torques * task.joint_vel).sum(axis=1)
    assert not len(task.finished["ids"])
    np.testing.assert_allclose(task.metric_sums["power"], expected)


def test_door_success_and_time_to_completion():
    task = make_task("push-door", small("push-door"))
    qpos, qvel = task.sim.qpos.copy(), task.sim.qvel.copy()
    qpos[[0, 1], task.hinge_qpos] = 1.5  # wide open (> pi/2 - 0.1) in envs 0 and 1
    task.sim.set_state(np.arange(4), qpos, qvel)
    task._refresh()
    task.episode_step[:] = [160, 100, 160, 160]
    task.pre_reward_update()
    out = task.episode_outcomes(np.arange(4))
    # env 0: open after 150 steps; env 1: open but too short; envs 2, 3: closed
    assert out["success"].tolist() == [1.0, 0.0, 0.0, 0.0]
    # time to completion: when the door was first open, whatever the episode's length
    assert out["time_to_open"][:2] == pytest.approx([160 * task.dt, 100 * task.dt])
    assert np.isnan(out["time_to_open"][2:]).all()


def test_mirrored_configurations():
    door = task_config("push-door")
    assert door.mirrored().door.side == "left" and door.mirrored().mirrored() == door
    dance = task_config("stand-dance")
    assert dance.mirrored() == dance  # drawn commands: symmetric ranges
    dance.commands.fixed = (0.1, 0.2, math.pi / 2)
    assert dance.mirrored().commands.fixed == (0.1, -0.2, -math.pi / 2)
    assert task_config("walk-slope").mirrored() == task_config("walk-slope")


def test_fixed_commands_turn_by_the_offset_at_every_resample():
    cmd = HeadingCommands(
        CommandConfig(fixed=(0.0, 0.0, math.pi / 2), resample_s=1.0), 1, 0.5, np.random.default_rng(0)
    )
    heading = np.array([0.3])
    cmd.sample(np.array([0]), heading)
    assert cmd.values[0, 2] == pytest.approx(0.3 + math.pi / 2)
    cmd.update(np.array([1.0]))  # 0.5 s: no resample
    cmd.update(np.array([1.0]))  # 1 s: the target turns on from the previous target, not the heading
    assert cmd.values[0, 2] == pytest.approx(0.3 + math.pi - 2 * math.pi)  # wrapped to (-pi, pi]


def test_physics_overrides():
    cfg = small(
        "stand-dance",
        physics=PhysicsConfig(timestep=0.002, integrator="RK4", cone="elliptic", solver="CG", iterations=30),
    )
    m = make_task("stand-dance", cfg).model
    assert m.opt.timestep == 0.002 and m.opt.integrator == mujoco.mjtIntegrator.mjINT_RK4
    assert (
        m.opt.cone == mujoco.mjtCone.mjCONE_ELLIPTIC
        and m.opt.solver == mujoco.mjtSolver.mjSOL_CG
        and m.opt.iterations == 30
    )
    with pytest.raises(ValueError, match="physics.integrator='Verlet'"):
        make_task("stand-dance", small("stand-dance", physics=PhysicsConfig(integrator="Verlet")))
    with pytest.raises(ValueError, match="physics.timestep must be positive"):
        make_task("stand-dance", small("stand-dance", physics=PhysicsConfig(timestep=0.0)))


def test_a_physics_solimp_reaches_every_geom_and_a_bad_one_is_refused():
    task = make_task("stand-dance", small("stand-dance", physics=PhysicsConfig(solimp=(0.95, 0.99, 0.001))))
    np.testing.assert_array_equal(task.model.geom_solimp[:, :3], np.tile([0.95, 0.99, 0.001], (task.model.ngeom, 1)))
    for bad in ((0.95, 0.99), (0.99, 0.95, 0.001), (0.9, 1.0, 0.001), (0.9, 0.95, 0.0)):
        with pytest.raises(ValueError, match="physics.solimp"):
            make_task("stand-dance", small("stand-dance", physics=PhysicsConfig(solimp=bad)))


def test_a_stiffer_solimp_keeps_the_feet_of_a_standing_robot_out_of_the_ground():
    """On four legs in the default pose, held by its PD for half a second: with
    MuJoCo's default impedance (dmax 0.95) the light, pressed feet sink over a
    centimetre into the plane; dmax 0.99 leaves them within 5 mm."""
    sunk = {}
    for solimp in (None, (0.95, 0.99, 0.001)):
        cfg = small("stand-dance", physics=PhysicsConfig(solimp=solimp))
        cfg.eval_mode, cfg.randomization.enabled = True, False
        task = make_task("stand-dance", cfg)
        q = task.sim.qpos.copy()
        q[:, 2], q[:, 3:7], q[:, 7:] = 0.32, [1.0, 0.0, 0.0, 0.0], task.default_q
        task.sim.set_state(np.arange(task.num_envs), q, 0.0 * task.sim.qvel)
        for _ in range(25):
            task.step(np.zeros((task.num_envs, task.nj)))
        sunk[solimp] = task.robot.foot_radius - task.foot_height  # how far each foot's sphere is in the ground
    assert np.all(sunk[None] > 0.01), sunk[None]
    assert np.all(np.abs(sunk[(0.95, 0.99, 0.001)]) < 0.005), sunk
