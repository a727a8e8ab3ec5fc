"""The task's symmetry holds in the real simulation, and the check catches
wrong declarations by naming them."""

import dataclasses

import numpy as np
import pytest

from skoop.envs import TASKS as ALL_TASKS
from skoop.envs import make_task, task_config
from skoop.envs.legged import ObsTerm
from skoop.envs.mirroring import mirror_env
from skoop.envs.symmetry_check import check_symmetry
from skoop.envs.tasks.stand_dance import StandDance
from skoop.robots import CYBERDOG2, ROBOTS
from skoop.symmetry import Field, Invariant

TASKS = sorted(ALL_TASKS)


def check_cfg(name, pairs=6):
    cfg = task_config(name)
    return dataclasses.replace(
        cfg,
        num_envs=2 * pairs,
        push_velocity=0.0,
        randomization=dataclasses.replace(cfg.randomization, observation_noise=False),
    )


@pytest.mark.parametrize("robot", sorted(ROBOTS))
@pytest.mark.parametrize("task", TASKS)
def test_mirrored_state_and_action_give_the_mirrored_step(task, robot):
    report = check_symmetry(task, robot, pairs=6, steps=8)
    assert report.ok(1e-10), report.table(1e-10)
    assert report.compared >= 24, "most pair-steps must be compared"
    assert report.reward_terms == set(reward_terms(task)), "every reward term was compared"
    assert report.errors[-1].group == "reward"


def reward_terms(task):
    return set(make_task(task, check_cfg(task, pairs=1)).reward_weights)


def test_a_wrong_observation_kind_is_named():
    class GravityDeclaredInvariant(StandDance):
        def frame_terms(self):
            terms = list(super().frame_terms())
            terms[0] = ObsTerm(Field("projected_gravity", Invariant(3)), terms[0].compute)
            return tuple(terms)

    report = check_symmetry("stand-dance", task=GravityDeclaredInvariant(check_cfg("stand-dance"), CYBERDOG2))
    assert not report.ok()
    policy = next(e for e in report.errors if e.group == "policy")
    assert policy.max_error > 0.01 and policy.worst.startswith("projected_gravity")


def test_a_wrong_joint_symmetry_breaks_the_dynamics():
    # a robot that claims its thighs (not its hips) flip under the reflection
    wrong = dataclasses.replace(CYBERDOG2, negated={"sagittal": ("thigh",)})
    report = check_symmetry("stand-dance", task=StandDance(check_cfg("stand-dance"), wrong))
    # the mirrored robots start outside their joint limits and terminate; the originals do not
    assert report.termination_mismatches > 0 and not report.ok(), report.table()


def test_the_mirror_of_the_mirror_is_the_original():
    t = make_task("stand-dance", check_cfg("stand-dance", pairs=2))
    t.step(np.random.default_rng(0).uniform(-0.3, 0.3, (4, 12)))
    before = (t.sim.qpos[:1].copy(), t.history[:1].copy(), t.commands.values[:1].copy())
    mirror_env(t, np.array([0]), np.array([1]))
    mirror_env(t, np.array([1]), np.array([0]))
    np.testing.assert_allclose(t.sim.qpos[:1], before[0], atol=1e-15)
    np.testing.assert_allclose(t.history[:1], before[1], atol=1e-15)
    np.testing.assert_allclose(t.commands.values[:1], before[2], atol=1e-15)


def test_pushing_the_door_is_symmetric():
    """A door so close that the robot touches it: contact with the door (and
    its mirror image on the other side) must mirror too."""
    from skoop.envs.tasks.push_door import DoorConfig, PushDoor

    cfg = check_cfg("push-door", pairs=6)
    cfg = dataclasses.replace(cfg, door=DoorConfig(ahead=(0.12, 0.16), aside=0.25, aside_spread=0.05))
    task = PushDoor(cfg, CYBERDOG2)
    report = check_symmetry("push-door", task=task, steps=10)
    assert report.ok(1e-6), report.table(1e-6)
    touching = task.contact_force[:, [task.contact_names.index(b) for b in ("base", "FL_hip", "FR_hip")]].max()
    door_moved = np.abs(task.hinge_velocity).max()
    assert touching > 0 or door_moved > 0, "the robot never reached the door: the test checks nothing about it"


def test_the_left_door_is_the_mirrored_task():
    from skoop.envs.tasks.push_door import DoorConfig

    cfg = dataclasses.replace(task_config("push-door"), num_envs=4, door=DoorConfig(side="left"))
    task = make_task("push-door", cfg)
    side = task.frame_layout.slice("door_side")
    assert np.all(task.last_obs["koopman"][:, side] == [0.0, 1.0])
    assert np.all(task.door_root[:, 1] < 0), "the hinge of the left door is on the robot's right"
