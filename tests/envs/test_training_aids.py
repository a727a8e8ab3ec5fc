"""The CPU training aids (LeggedConfig.restart_from_standing, .assist and
.gravity_relief): what they do, and that evaluation never gets them."""

import math

import numpy as np
import pytest

from skoop.envs import LeggedTask, make_task, task_config
from skoop.envs.mirroring import mirror_env
from skoop.envs.tasks.stand_dance import StandDance
from skoop.robots import get_robot
from skoop.symmetry import C2


def stand_dance(n=4, **env):
    cfg = task_config("stand-dance")
    cfg.num_envs = n
    for key, value in env.items():
        setattr(cfg, key, value)
    return make_task("stand-dance", cfg)


def stand_up(task, env, step=40):
    """Put env `env` on its rear legs (body x axis near vertical), `step` steps into its episode."""
    q, v = task.sim.qpos[[env]].copy(), task.sim.qvel[[env]]
    half = -0.45 * math.pi / 2  # a pitch of -81 deg: the body x axis tilts up
    q[0, 3:7] = [math.cos(half), 0.0, math.sin(half), 0.0]
    q[0, 2] = 0.45
    task.sim.set_state(np.array([env]), q, 0.0 * v)  # at rest
    task._refresh()
    task.episode_step[env] = step


def test_a_restart_continues_a_copy_of_a_standing_env():
    task = stand_dance(restart_from_standing=1.0)
    stand_up(task, 0)
    task.actions[0] = 0.3
    task._handle_resets(np.array([1, 3]))
    for env in (1, 3):
        np.testing.assert_array_equal(task.sim.qpos[env], task.sim.qpos[0])
        np.testing.assert_array_equal(task.actions[env], task.actions[0])
        assert task.episode_step[env] == 40 and task.restarted[env]
    # env 2 did not reset; a fresh reset clears the flag
    assert not task.restarted[[0, 2]].any()
    task.reset(np.array([1]))
    assert not task.restarted[1] and task.episode_step[1] == 0


def test_no_restart_without_a_standing_env_nor_in_evaluation():
    task = stand_dance(restart_from_standing=1.0)
    stand_up(task, 0, step=10)  # still within its first steps: no candidate
    task._handle_resets(np.array([1]))
    assert not task.restarted.any() and task.episode_step[1] == 0
    evaluation = stand_dance(restart_from_standing=1.0, eval_mode=True)
    stand_up(evaluation, 0)
    evaluation._handle_resets(np.array([1]))
    assert not evaluation.restarted.any()


def test_the_log_keeps_the_length_of_normally_started_episodes_apart():
    task = stand_dance(restart_from_standing=1.0)
    stand_up(task, 0)
    task._handle_resets(np.array([1]))
    task.episode_step[:] = [0, 70, 20, 0]
    log = task._handle_resets(np.array([1, 2]))
    assert log["episode/length"] == 45.0
    assert log["episode/length_normal_start"] == 20.0  # env 1 had restarted


@pytest.mark.parametrize("name", ["push-door", "walk-slope"])
def test_restarts_are_refused_where_copies_are_not_valid_states(name):
    cfg = task_config(name)
    cfg.num_envs = 2
    cfg.restart_from_standing = 0.5
    with pytest.raises(ValueError, match="restart_from_standing must be 0"):
        make_task(name, cfg)
    with pytest.raises(ValueError, match=r"share of resets in \[0, 1\]"):
        stand_dance(restart_from_standing=1.5)


def assisted(n=4, **assist):
    cfg = task_config("stand-dance")
    cfg.num_envs, cfg.assist.kp, cfg.assist.kd = n, 60.0, 10.0
    for key, value in assist.items():
        setattr(cfg.assist, key, value)
    return make_task("stand-dance", cfg)


def test_the_assist_turns_a_standing_trunk_toward_upright_only():
    task = assisted()
    stand_up(task, 0)
    task.assist.apply(task)
    torque = task.sim.xfrc_applied[0, task.base_id, 3:6].copy()
    # x points up and a little back of the target [0.2, 0, 1]: the torque turns it forward (about +y)
    assert torque[1] > 0 and abs(torque[0]) < 1e-9 and np.all(task.sim.xfrc_applied[0, task.base_id, :3] == 0)
    # the others lie on four legs, beyond the gate: rising is theirs to do
    assert np.all(task.sim.xfrc_applied[1:] == 0)
    task.assist.scale = 0.5
    task.assist.apply(task)
    np.testing.assert_allclose(task.sim.xfrc_applied[0, task.base_id, 3:6], 0.5 * torque, rtol=1e-12)


def test_the_assist_scale_follows_the_episode_lengths():
    task = assisted(step=0.1, every_steps=2)
    assert task.assist.scale == 1.0
    ends = np.array([0, 1])

    def check(lengths, common_step):
        task.episode_step[ends] = lengths
        task.common_step = common_step
        task.assist.adapt(task, ends)
        return task.assist.scale

    assert check([700, 500], 2) == pytest.approx(0.9)  # 60 % of the episode: lower
    assert check([700, 500], 3) == pytest.approx(0.9)  # not a check step: only counted
    assert check([100, 100], 4) == pytest.approx(0.9)  # 350 of 1 000 on average since the last check: keep
    assert check([100, 100], 6) == pytest.approx(1.0)  # 10 %: raise
    assert check([300, 400], 8) == pytest.approx(1.0)  # between the bounds: keep
    state = task.training_state()
    fresh = assisted(step=0.1, every_steps=2)
    task.assist.scale = 0.3
    fresh.load_training_state(task.training_state())
    assert fresh.assist.scale == 0.3 and state["assist_scale"] == 1.0


def test_the_assist_torque_reaches_the_physics():
    """One control step from rest, standing: the assisted trunk turns forward (about +y) faster."""
    rate = {}
    for kp in (0.0, 60.0):
        task = assisted(kp=kp, kd=0.0) if kp else stand_dance()
        stand_up(task, 0)
        task.step(np.zeros((4, 12)))
        rate[kp] = task.base_ang_vel[0, 1]  # body frame; the body y axis stays the world's
    assert rate[60.0] > rate[0.0] + 0.1, rate


def test_evaluation_is_never_assisted():
    cfg = task_config("stand-dance")
    cfg.num_envs, cfg.eval_mode, cfg.assist.kp = 2, True, 60.0
    task = make_task("stand-dance", cfg)
    task.step(np.zeros((2, 12)))
    assert task.assist.scale == 0.0 and np.all(task.sim.xfrc_applied == 0)


def test_tasks_without_an_upright_direction_refuse_the_assist():
    class NoStance(StandDance):
        upright_direction = LeggedTask.upright_direction

    cfg = task_config("stand-dance")
    cfg.num_envs, cfg.assist.kp = 2, 10.0
    with pytest.raises(ValueError, match="declares no upright direction"):
        NoStance(cfg, get_robot("cyberdog2"))


@pytest.mark.parametrize("name", ["walk-slope", "push-door"])
def test_every_task_stands_toward_its_upright_reward(name):
    """The assist's target is the direction the task's upright reward pays most for."""
    cfg = task_config(name)
    cfg.num_envs = 2
    task = make_task(name, cfg)
    u = task.upright_direction()
    np.testing.assert_allclose(np.linalg.norm(u, axis=1), 1.0)
    lean = cfg.upright_lean
    np.testing.assert_allclose(u[:, 2] / np.hypot(u[:, 0], u[:, 1]), 1.0 / lean)


def with_gait_prior(name="stand-dance", n=4, thigh=-0.4, calf=0.7, ramp_steps=20):
    cfg = task_config(name)
    cfg.num_envs = n
    cfg.gait_prior.thigh, cfg.gait_prior.calf, cfg.gait_prior.ramp_steps = thigh, calf, ramp_steps
    return make_task(name, cfg)


def rear_joint(task, leg, kind):
    return task.robot.joint_names.index(f"{leg}_{kind}")


def test_the_gait_prior_is_off_by_default_and_in_the_first_steps():
    task = stand_dance()
    task.episode_step[:] = 200
    assert not np.any(task.gait_prior())
    prior = with_gait_prior()
    prior.gait_index[:] = 0.75  # RL at the top of its swing
    prior.episode_step[:] = prior.cfg.allow_contact_steps  # rising: its own job
    assert not np.any(prior.gait_prior())


def test_the_gait_prior_lifts_the_swinging_rear_leg_on_feet_clearance_profile():
    task = with_gait_prior()
    g, start = task.cfg.gait_prior, task.cfg.allow_contact_steps
    task.gait_index[:] = [0.75, 0.25, 0.875, 0.75]  # RL's phase; RR's is half a cycle on
    task.episode_step[:] = [start + g.ramp_steps] * 3 + [start + g.ramp_steps // 2]
    offsets = task.gait_prior()
    rl_thigh, rl_calf = rear_joint(task, "RL", "thigh"), rear_joint(task, "RL", "calf")
    rr_thigh, rr_calf = rear_joint(task, "RR", "thigh"), rear_joint(task, "RR", "calf")
    np.testing.assert_allclose(offsets[0, [rl_thigh, rl_calf, rr_thigh, rr_calf]], [-0.4, 0.7, 0.0, 0.0])
    np.testing.assert_allclose(offsets[1, [rl_thigh, rl_calf, rr_thigh, rr_calf]], [0.0, 0.0, -0.4, 0.7])
    np.testing.assert_allclose(offsets[2, [rl_thigh, rl_calf]], [-0.2, 0.35])  # halfway down
    np.testing.assert_allclose(offsets[3, [rl_thigh, rl_calf]], [-0.2, 0.35])  # halfway up the ramp
    others = np.ones(task.nj, bool)
    others[[rl_thigh, rl_calf, rr_thigh, rr_calf]] = False
    assert not np.any(offsets[:, others])
    # and it reaches the position targets of every sub-step
    task.actions[:] = task.last_actions[:] = task.older_actions[:] = 0.3
    targets = task._control_sequence()
    policy_part = task.default_q + task.robot.action_scale * 0.3
    np.testing.assert_allclose(targets - policy_part, np.broadcast_to(offsets[:, None, :], targets.shape))


def test_the_gait_prior_is_equivariant():
    for name in ("stand-dance", "push-door"):
        task = with_gait_prior(name, n=8)
        task.gait_index[:] = np.random.default_rng(0).uniform(0, 1, 8)
        task.episode_step[:] = [31, 40, 45, 60, 100, 35, 50, 90]
        src, dst = np.arange(4), np.arange(4, 8)
        mirror_env(task, src, dst)
        act = task.representations(C2)["actions"]
        offsets = task.gait_prior()
        assert np.abs(offsets[src]).max() > 0.1
        np.testing.assert_allclose(offsets[dst], act.act(1, offsets[src]), atol=1e-12)


def test_the_door_lifts_its_rear_feet_on_its_own_profile():
    task = with_gait_prior("push-door", n=2)
    task.gait_index[:] = [0.25, 0.75]  # sin 2 pi phi = +1: RL's turn, -1: RR's
    task.episode_step[:] = 200
    offsets = task.gait_prior()
    assert offsets[0, rear_joint(task, "RL", "calf")] == pytest.approx(0.7)
    assert offsets[0, rear_joint(task, "RR", "calf")] == 0.0
    assert offsets[1, rear_joint(task, "RR", "calf")] == pytest.approx(0.7)


def test_a_gait_prior_without_a_ramp_is_refused():
    with pytest.raises(ValueError, match="gait_prior.ramp_steps"):
        with_gait_prior(ramp_steps=0)


def relieved(n=4, share=0.6, **relief):
    cfg = task_config("stand-dance")
    cfg.num_envs, cfg.gravity_relief.share = n, share
    for key, value in relief.items():
        setattr(cfg.gravity_relief, key, value)
    return make_task("stand-dance", cfg)


def test_relieved_gravity_reaches_the_physics_and_follows_the_scale():
    """Free fall from rest for one control step: gravity is uniform, so the
    motion differs from full gravity's only by (1 - factor) g t in every
    body's vertical velocity."""
    qvel = {}
    for scale in (0.0, 0.5, 1.0):
        task = relieved(n=2)  # the same seed: the same draws
        task.gravity_relief.scale = scale
        q = task.sim.qpos.copy()
        q[:, 2] = 2.0  # far above the ground
        task.sim.set_state(np.arange(2), q, 0.0 * task.sim.qvel)
        task.step(np.zeros((2, 12)))
        qvel[scale] = task.sim.qvel.copy()
        # the analysis copy of an env has its gravity too
        factor = 1.0 - 0.6 * scale
        np.testing.assert_allclose(task.sim.env_model(1).opt.gravity, factor * task.model.opt.gravity)
    g, t = task.model.opt.gravity[2], task.dt
    for scale in (0.5, 1.0):
        difference = qvel[scale] - qvel[0.0]
        np.testing.assert_allclose(difference[:, 2], -0.6 * scale * g * t, rtol=1e-6)
        np.testing.assert_allclose(np.delete(difference, 2, axis=1), 0.0, atol=1e-9)


def test_the_gravity_relief_scale_follows_the_episode_lengths_and_is_checkpointed():
    task = relieved(step=0.1, every_steps=2)
    ends = np.array([0, 1])
    task.episode_step[ends] = [700, 500]
    task.common_step = 2
    task.gravity_relief.adapt(task, ends)  # 60 % of the episode: less relief
    assert task.gravity_relief.scale == pytest.approx(0.9)
    assert task.gravity_relief.factor == pytest.approx(1.0 - 0.6 * 0.9)
    fresh = relieved(step=0.1, every_steps=2)
    fresh.load_training_state(task.training_state())
    assert fresh.gravity_relief.scale == pytest.approx(0.9)


def test_evaluation_has_full_gravity():
    cfg = task_config("stand-dance")
    cfg.num_envs, cfg.eval_mode, cfg.gravity_relief.share = 2, True, 0.6
    task = make_task("stand-dance", cfg)
    task.step(np.zeros((2, 12)))
    assert not task.gravity_relief.on and task.gravity_relief.factor == 1.0
    np.testing.assert_array_equal(task.sim.env_model(0).opt.gravity, task.model.opt.gravity)


@pytest.mark.parametrize("share", [-0.1, 1.0])
def test_a_relief_outside_its_range_is_refused(share):
    with pytest.raises(ValueError, match="gravity_relief.share"):
        relieved(share=share)
