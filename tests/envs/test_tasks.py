"""Every task: smoke run, determinism, logging, bad input; the VecEnv adapter."""

import dataclasses

import mujoco
import numpy as np
import pytest
import torch

from skoop.envs import TASKS, RslRlVecEnv, make_task, task_config
from skoop.robots import ROBOTS, get_robot

ALL = sorted(TASKS)
# the tasks that start sitting and get up, within their first allow_contact_steps
GETTING_UP = [name for name in ALL if task_config(name).allow_contact_steps > 0]


def random_spread(name):
    """Random targets wild enough to end episodes: a four-legged stance (a task
    that does not get up) outlasts small ones."""
    return 1.0 if name in GETTING_UP else 8.0


def small(name, **kw):
    return dataclasses.replace(task_config(name), num_envs=8, **kw)


@pytest.mark.parametrize("robot", sorted(ROBOTS))
@pytest.mark.parametrize("name", ALL)
def test_200_random_steps(name, robot):
    task = make_task(name, small(name), robot)
    assert task.robot.name == robot
    rng = np.random.default_rng(0)
    dims = {k: v.shape[1] for k, v in task.last_obs.items()}
    assert dims == {
        "policy": task.policy_layout.dim,
        "privileged": task.privileged_layout.dim,
        "koopman": task.frame_layout.dim,
    }
    spread = random_spread(name)
    resets, logs = 0, []
    for _ in range(200):
        obs, rew, done, time_out, log = task.step(rng.uniform(-spread, spread, (8, task.nj)))
        assert all(np.all(np.isfinite(v)) for v in obs.values()) and np.all(np.isfinite(rew))
        assert rew.shape == done.shape == (8,) and np.all(rew >= 0)
        resets += done.sum()
        if log:
            logs.append(log)
    assert resets > 0, "random actions must end episodes"
    assert logs and "episode/length" in logs[0] and any(k.startswith("episode/reward_") for k in logs[0])
    assert np.all(task.episode_step < task.max_episode_length)


@pytest.mark.parametrize("name", ALL)
def test_same_seed_same_trajectory(name):
    runs = []
    for _ in range(2):
        task = make_task(name, small(name, seed=3))
        rng = np.random.default_rng(1)
        out = [task.step(rng.uniform(-0.5, 0.5, (8, task.nj)))[0]["policy"] for _ in range(30)]
        runs.append(np.stack(out))
    np.testing.assert_array_equal(runs[0], runs[1])
    other = make_task(name, small(name, seed=4)).last_obs["privileged"]
    assert not np.array_equal(other, make_task(name, small(name, seed=3)).last_obs["privileged"])


def test_time_outs_come_at_the_episode_length():
    task = make_task("stand-dance", small("stand-dance"))
    task.episode_step[:] = task.max_episode_length - 1
    *_, done, time_out, _ = task.step(np.zeros((8, task.nj)))
    assert np.all(time_out) and np.all(done) and np.all(task.episode_step == 0)


@pytest.mark.parametrize(
    "actions, match",
    [(np.full((8, 12), np.nan), "NaN"), (np.zeros((8, 11)), "shape"), (np.zeros((7, 12)), "shape")],
)
def test_bad_actions_raise(actions, match):
    with pytest.raises(ValueError, match=match):
        make_task("stand-dance", small("stand-dance")).step(actions)


def test_unknown_names_raise():
    with pytest.raises(KeyError, match="stand-dance"):
        make_task("moonwalk")
    with pytest.raises(KeyError, match="cyberdog2"):
        make_task("stand-dance", robot="spot")
    with pytest.raises(TypeError, match="StandDanceConfig"):
        make_task("stand-dance", cfg=object())


def test_overrides_reach_the_physics():
    task = make_task("stand-dance", small("stand-dance", friction=0.4, added_mass=0.5, armature=0.002))
    assert np.all(task.sim.expand("geom_friction")[:, :, 0] == 0.4)
    base = task.model.body("base").id
    assert np.allclose(task.sim.expand("body_mass")[:, base], task.model.body_mass[base] + 0.5)
    assert np.all(task.model.dof_armature[6:] == 0.002)


def test_an_env_model_carries_that_envs_physics():
    task = make_task("stand-dance", small("stand-dance"))
    for env in (0, 3):
        model = task.sim.env_model(env)
        for field in ("geom_friction", "geom_solref", "body_mass", "dof_damping", "actuator_gainprm"):
            assert np.array_equal(getattr(model, field), task.sim.expand(field)[env]), field
    assert not np.array_equal(task.sim.env_model(0).geom_friction, task.sim.env_model(3).geom_friction)
    assert not np.array_equal(task.model.geom_friction, task.sim.env_model(0).geom_friction)  # a copy, drawn values
    with pytest.raises(IndexError, match="outside the batch of 8"):
        task.sim.env_model(8)


def test_an_env_model_steps_as_that_env_does():
    """The copy's derived constants (subtree masses, the constraints' inverse
    weights) follow its drawn masses and inertias, as the batch's do."""
    import mujoco

    task = make_task("stand-dance", small("stand-dance"))
    rng = np.random.default_rng(0)
    for _ in range(10):
        task.step(rng.uniform(-1, 1, (task.num_envs, task.nj)))
    sim, ctrl = task.sim, task.sim.ctrl.copy()
    data = []
    for env in (0, 3):
        model = sim.env_model(env)
        d = mujoco.MjData(model)
        d.qpos[:], d.qvel[:], d.ctrl[:] = sim.qpos[env], sim.qvel[env], ctrl[env]
        data.append((env, model, d))
    substeps = task.cfg.control.decimation  # one policy step
    sim.step(np.repeat(ctrl[:, None, :], substeps, axis=1))
    for env, model, d in data:
        for _ in range(substeps):
            mujoco.mj_step(model, d)
        assert np.allclose(d.qpos, sim.qpos[env], atol=1e-9) and np.allclose(d.qvel, sim.qvel[env], atol=1e-7), env


def test_the_drawn_restitution_reaches_the_contacts():
    """MuJoCo mixes the two geoms' solref in a contact: the damping ratio that
    models the drawn restitution must be the contact's, not half of it."""
    import mujoco

    task = make_task("stand-dance", small("stand-dance"))
    for env in (0, 5):
        model = task.sim.env_model(env)
        data = mujoco.MjData(model)
        data.qpos[:] = task.sim.qpos[env]
        mujoco.mj_forward(model, data)
        e = task.physical.restitution[env]
        want = -np.log(e) / np.sqrt(np.pi**2 + np.log(e) ** 2)
        assert data.ncon > 0
        for c in data.contact[: data.ncon]:
            assert c.solref[1] == pytest.approx(want)


def test_short_episodes_do_not_promote_the_command_curriculum():
    task = make_task("stand-dance", small("stand-dance"))
    w, ids = task.cfg.rewards.tracking_lin_vel, np.arange(task.num_envs)
    task.common_step = task.max_episode_length  # the curriculum's turn
    start = list(task.commands.v_x_range)
    task.episode_step[:] = 50
    task.episode_sums["tracking_lin_vel"][:] = 0.9 * w * task.dt * 50  # tracked well, but for 1 s only
    task.update_curricula(ids, {})
    assert task.commands.v_x_range == start
    task.episode_step[:] = task.max_episode_length
    task.episode_sums["tracking_lin_vel"][:] = 0.9 * w * task.dt * task.max_episode_length
    task.update_curricula(ids, {})
    assert task.commands.v_x_range[1] > start[1]


def test_door_pushes_also_slow_the_robot_down():
    task = make_task("push-door", small("push-door"))
    dv = np.concatenate([task.push_change(0.2) for _ in range(100)])
    assert dv[:, 0].min() >= -0.4 and dv[:, 0].max() <= 0.2 and dv[:, 1].min() >= -0.2 and dv[:, 1].max() <= 0.2
    assert dv[:, 0].mean() == pytest.approx(-0.1, abs=0.02) and dv[:, 1].mean() == pytest.approx(0.0, abs=0.02)


def test_evaluation_keeps_the_centre_of_mass_in_place():
    assert np.any(make_task("stand-dance", small("stand-dance")).physical.com_offset != 0)
    assert np.all(make_task("stand-dance", small("stand-dance", eval_mode=True)).physical.com_offset == 0)


def test_robots_past_the_top_slope_level_go_to_a_random_level():
    task = make_task("walk-slope", small("walk-slope"))
    top, ids = task.cfg.terrain.levels - 1, np.arange(task.num_envs)
    task.level[:] = top
    task.start_pos[:] = task.base_pos - np.array([2.0, 0.0, 0.0])  # travelled 2 m: up
    task.update_curricula(ids, {})
    assert np.all((task.level >= 0) & (task.level <= top)) and np.any(task.level != top)


def test_eval_mode_turns_off_noise_and_pushes():
    task = make_task("stand-dance", small("stand-dance", eval_mode=True))
    np.testing.assert_array_equal(task.frame(), task.frame())  # no noise: the same state reads the same
    noisy = make_task("stand-dance", small("stand-dance"))
    diff = np.abs(noisy.frame() - noisy.frame()).max(axis=0)
    gravity = noisy.frame_layout.slice("projected_gravity")
    assert 0 < diff[gravity].max() <= 0.1 and diff[noisy.frame_layout.slice("commands")].max() == 0
    qv = task.sim.qvel.copy()
    task.common_step = task.push_interval
    task._push()
    np.testing.assert_array_equal(task.sim.qvel, qv)
    pushed = make_task("stand-dance", small("stand-dance", eval_mode=True, push_velocity=0.3))
    qv = pushed.sim.qvel.copy()
    pushed.common_step = pushed.push_interval
    pushed._push()
    assert 0 < np.abs(pushed.sim.qvel - qv).max() <= 0.3


def test_vec_env_adapter_speaks_rsl_rl():
    env = RslRlVecEnv(make_task("stand-dance", small("stand-dance")))
    obs = env.get_observations()
    assert set(obs.keys()) == {"policy", "privileged", "koopman"} and obs["policy"].dtype == torch.float32
    env.episode_length_buf = torch.full((8,), 5)
    assert np.all(env.task.episode_step == 5)
    obs, rew, done, extras = env.step(torch.zeros(8, 12))
    assert rew.shape == (8,) and done.dtype == torch.bool and extras["time_outs"].dtype == torch.bool
    assert env.num_actions == 12 and env.max_episode_length == 1000
    with pytest.raises(ValueError, match="shape"):
        env.step(torch.zeros(8, 3))


@pytest.mark.parametrize("name", ALL)
def test_the_log_says_which_termination_ended_each_episode(name):
    """Each ended episode is flagged by the terms that fired; the log's share
    of episodes per term comes from those flags (a time-out is a term too)."""
    task = make_task(name, small(name))
    rng = np.random.default_rng(0)
    seen, spread = {}, random_spread(name)
    for _ in range(120):
        *_, done, time_out, log = task.step(rng.uniform(-spread, spread, (8, task.nj)))
        if not done.any():
            continue
        fin = task.finished
        flags = {
            k.removeprefix("ended_by_"): v
            for k, v in fin.items()
            if k.startswith("ended_by_") and not k.startswith("ended_by_contact_")
        }
        assert set(flags) == set(task.termination_terms()) | {"time_out"}
        fired = np.stack(list(flags.values()))
        assert np.all(fired.any(axis=0)), "every ended episode names at least one reason"
        np.testing.assert_array_equal(flags["time_out"], time_out[fin["ids"]])
        for k, v in flags.items():
            np.testing.assert_array_equal(log[f"termination/{k}"], v)
            seen[k] = seen.get(k, 0) + v.sum()
        # a contact ending names the bodies that touched
        bodies = np.stack([fin[f"ended_by_contact_{b}"] for b in task.banned_bodies])
        np.testing.assert_array_equal(bodies.any(axis=0), flags["contact"] > 0)
    assert seen.get("contact", 0) > 0, "random actions end episodes by banned contacts"


def test_a_terminated_episode_is_flagged_by_its_term_only():
    task = make_task("stand-dance", small("stand-dance"))
    task.step(np.zeros((8, task.nj)))
    task.episode_step[:] = 10
    env = np.array([0])
    qpos, qvel = task.sim.qpos[env].copy(), np.zeros_like(task.sim.qvel[env])
    qpos[0, 7 + 1] = task.q_limits[1][1] - 0.01  # the FL thigh 0.6 deg from its upper limit, held there
    task.sim.set_state(env, qpos, qvel)
    task._refresh()
    task.prev_joint_pos[0] = task.joint_pos[0]
    hold = (qpos[0, 7 : 7 + task.nj] - task.default_q) / task.robot.action_scale
    task.older_actions[0] = task.last_actions[0] = task.actions[0] = hold  # the lagged targets hold it too
    *_, done, _, _ = task.step(task.actions.copy())
    assert done[0]
    fin = task.finished
    row = int(np.flatnonzero(fin["ids"] == 0)[0])
    ended = {k.removeprefix("ended_by_") for k, v in fin.items() if k.startswith("ended_by_") and v[row]}
    assert ended == {"joint_limit"}


@pytest.mark.parametrize("name", GETTING_UP)
def test_termination_thresholds_come_from_the_config(name):
    """Each shared term reads its threshold from cfg.terminations: a joint 0.2 rad
    from where it was, a rear foot 5 cm up and a thigh 4 deg from its limit end
    the episode at the reference's thresholds and not at looser ones."""
    from skoop.envs import terminations as T

    def probe(**thresholds):
        cfg = small(name)
        cfg.terminations = dataclasses.replace(cfg.terminations, **thresholds)
        task = make_task(name, cfg)
        task.step(np.zeros((8, task.nj)))
        task.episode_step[:] = 10  # inside the get-up window
        task.prev_joint_pos[:] = task.joint_pos
        task.prev_joint_pos[0, 1] -= 0.4  # env 0: a jump of 0.4 rad
        task.foot_height[1, task.rear_ids[0]] = 0.07  # env 1: a rear foot 7 cm up
        task.joint_pos[2, 1] = task.q_limits[1][1] - np.radians(4)  # env 2: a thigh 4 deg from its limit
        return T.joint_jump(task)[:3], T.rear_foot_up(task)[:3], T.joint_limit(task)[:3]

    jump, foot, limit = probe()
    assert jump[0] and foot[1] and limit[2]
    jump, foot, limit = probe(joint_jump=0.5, rear_foot_height=0.08, joint_limit_margin=np.radians(3))
    assert not (jump[0] or foot[1] or limit[2])


def test_link_mass_ranges_come_from_the_config():
    cfg = small("stand-dance")
    cfg.randomization.link_mass = dataclasses.replace(cfg.randomization.link_mass, thigh=(0.2, 0.3), foot=(0.0, 0.0))
    task = make_task("stand-dance", cfg)
    kinds = np.array([name.split("_")[-1] for name in task.contact_names])
    thighs = task.physical.link_mass_offset[:, kinds == "thigh"]
    assert np.all((thighs >= 0.2) & (thighs <= 0.3))
    assert np.all(task.physical.link_mass_offset[:, kinds == "foot"] == 0.0)
    calves = task.physical.link_mass_offset[:, kinds == "calf"]
    assert np.all(np.abs(calves) <= 0.05) and calves.std() > 0  # the default range, still drawn


def test_a_task_s_reward_terms_and_its_reward_settings_must_match():
    """Each weight of cfg.rewards has one term labelled by its field: a missing,
    extra or repeated term is an error naming it, not a silently unused weight."""
    from skoop.envs.rewards import RewardTerm
    from skoop.envs.tasks.stand_dance import StandDance

    def task_with(edit):
        class Edited(StandDance):
            def reward_terms(self):
                return edit(super().reward_terms())

        return Edited(small("stand-dance"), get_robot("cyberdog2"))

    with pytest.raises(ValueError, match=r"settings \['upright'\] have no term"):
        task_with(lambda terms: tuple(t for t in terms if t.name != "upright"))
    with pytest.raises(ValueError, match=r"terms \['bonus'\] no setting"):
        task_with(lambda terms: (*terms, RewardTerm("bonus", 1.0, lambda: np.zeros(8))))
    with pytest.raises(ValueError, match=r"terms \['tracking_lin_vel'\] repeated"):
        task_with(lambda terms: (*terms, terms[0]))


@pytest.mark.parametrize("randomised", [False, True])
def test_the_robot_com_is_mujocos_with_each_envs_masses(randomised):
    cfg = task_config("stand-dance")
    cfg.num_envs, cfg.randomization.enabled = 3, randomised
    task = make_task("stand-dance", cfg)
    for _ in range(3):
        task.step(np.zeros((3, task.nj)))
    ids = np.arange(3)
    task.sim.set_state(ids, task.sim.qpos.copy(), task.sim.qvel.copy())  # kinematics at this very state
    for env in ids:
        model = task.sim.env_model(env)
        data = mujoco.MjData(model)
        data.qpos[:] = task.sim.qpos[env]
        mujoco.mj_kinematics(model, data)
        mujoco.mj_comPos(model, data)
        np.testing.assert_allclose(task.robot_com()[env], data.subtree_com[task.base_id], atol=1e-12)
