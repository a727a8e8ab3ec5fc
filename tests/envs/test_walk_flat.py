"""walk-flat, the four-legged check task: its start, its feet_air_time rule, its termination."""

import dataclasses

import numpy as np
import pytest

from skoop.envs import make_task, task_config


def nominal(num_envs=4, **kw):
    cfg = task_config("walk-flat")
    off = dataclasses.replace(cfg.randomization, enabled=False, push_velocity=0.0, observation_noise=False)
    return dataclasses.replace(cfg, num_envs=num_envs, randomization=off, **kw)


def test_episodes_start_standing_on_four_feet_and_stand_still_with_zero_actions():
    task = make_task("walk-flat", nominal())
    assert np.all(task.foot_height < 0.05), "every foot starts at the ground (the joints +-0.1 rad)"
    for _ in range(100):
        _, _, done, _, _ = task.step(np.zeros((task.num_envs, task.nj)))
        assert not done.any(), "the default pose holds the robot up"
    assert task.contact(tuple(task.feet), 1.0).all(), "on all four feet"
    assert np.all(task.base_pos[:, 2] > 0.2)
    assert np.all(np.abs(task.joint_pos - task.default_q) < 0.1)


def _air_time_reward(task, airborne_steps, command):
    """feet_air_time of a sequence: foot 0 touching, `airborne_steps` steps in
    the air, then touching again (the others always touching); returns the
    value at each step."""
    feet = [task.contact_names.index(f) for f in task.feet]
    task.commands.values[:] = command
    values = []
    for touching in [True] + [False] * airborne_steps + [True, True]:
        task.contact_force[:, feet] = 10.0
        task.contact_force[:, feet[0]] = 10.0 if touching else 0.0
        task._track_feet_air()
        values.append(task._feet_air_time()[0])
    return np.array(values)


def test_feet_air_time_pays_a_landing_its_time_in_the_air_minus_the_target():
    task = make_task("walk-flat", nominal())
    dt, target = task.dt, task.cfg.air_time_target
    # 30 steps (0.6 s) in the air, then the landing
    values = _air_time_reward(task, 30, [0.5, 0.0, 0.0])
    assert values[-2] == pytest.approx(30 * dt - target, abs=1e-9)
    assert np.count_nonzero(values) == 1, "only the landing pays"
    # a short step costs
    short = _air_time_reward(make_task("walk-flat", nominal()), 10, [0.5, 0.0, 0.0])
    assert short[-2] == pytest.approx(10 * dt - target, abs=1e-9) and short[-2] < 0
    # standing still is not asked to step
    still = _air_time_reward(make_task("walk-flat", nominal()), 30, [0.05, 0.0, 0.0])
    assert not still.any()


def test_only_the_trunk_touching_ends_an_episode():
    task = make_task("walk-flat", nominal())
    calves = [task.contact_names.index(b) for b in task.robot.bodies("calf")]
    base = task.contact_names.index(task.robot.base_body)
    task.contact_force[:] = 0.0
    task.contact_force[:, calves] = 50.0
    assert not task.termination_terms()["contact"].any()
    task.contact_force[1, base] = 50.0
    assert task.termination_terms()["contact"].tolist() == [False, True, False, False]
    assert set(task.termination_terms()) == {"contact"}
