"""Walk flat: walk on all four legs over flat ground, following velocity and
heading commands. Not a task of the paper: a check that skoop learns
locomotion at CPU scale, beside the paper's two-legged tasks that it has not
learnt yet (README "Results on a laptop CPU").

Its rewards are the standard quadruped velocity-tracking set with the
weights of legged_gym (Rudin et al. 2022, "Learning to walk in minutes using
massively parallel deep RL"): velocity tracking, feet air time, and small
penalties on vertical and rolling motion, torques, joint accelerations,
action changes and knee or thigh contacts. Episodes start standing in the
default pose and end when the trunk touches the ground. The robot, control,
randomisation and pushes are the paper tasks' (TASKS.md).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from skoop.envs import rewards as R
from skoop.envs import terminations as T
from skoop.envs.commands import CommandConfig
from skoop.envs.config import RewardCurriculumConfig
from skoop.envs.legged import ObsTerm
from skoop.envs.tasks.stand_dance import StandDance, StandDanceConfig
from skoop.symmetry import Axial, Field, Joints, Polar, VelocityCommand


@dataclass
class WalkFlatRewards:
    """Weights (multiplied by dt in the env); 0 disables a term."""

    tracking_lin_vel: float = 1.0
    tracking_ang_vel: float = 0.5
    feet_air_time: float = 1.0
    lin_vel_z: float = -2.0
    ang_vel_xy: float = -0.05
    torques: float = -1e-5
    dof_acc: float = -2.5e-7
    action_rate: float = -0.01
    collision: float = -1.0
    dof_pos_limits: float = -10.0


@dataclass
class WalkFlatConfig(StandDanceConfig):
    rewards: WalkFlatRewards = field(default_factory=WalkFlatRewards)  # type: ignore[assignment]
    commands: CommandConfig = field(
        default_factory=lambda: CommandConfig(v_x=(-0.6, 0.6), v_y=(-0.3, 0.3), heading_offset=(-np.pi, np.pi))
    )
    # legged_gym has no penalty curriculum: the weights are final from the start
    reward_curriculum: RewardCurriculumConfig = field(default_factory=lambda: RewardCurriculumConfig(enabled=False))
    allow_contact_steps: int = 0  # nothing to get up from: contacts count from the first step
    tracking_sigma: float = 0.25  # exp(-err^2 / sigma) of both tracking terms
    air_time_target: float = 0.5  # s: feet_air_time pays steps longer than this
    command_deadband: float = 0.1  # m/s: feet_air_time pays only while |v_xy command| is above it


class WalkFlat(StandDance):
    """Commands (and their mirror) as the stand dance's; everything else its own."""

    cfg: WalkFlatConfig

    def _allocate(self) -> None:
        super()._allocate()
        n = self.num_envs
        self.feet_air = np.zeros((n, len(self.feet)))  # s since each foot last touched
        self.feet_touched = np.zeros((n, len(self.feet)), dtype=bool)  # in contact at the last step
        # this step's touchdowns and the time in the air that each ended
        self.feet_landing = np.zeros((n, len(self.feet)), dtype=bool)
        self.air_at_landing = np.zeros((n, len(self.feet)))

    def initial_joint_pos(self) -> np.ndarray:
        return self.default_q

    def reset_task(self, ids: np.ndarray) -> None:
        super().reset_task(ids)
        self.feet_air[ids] = 0.0
        self.feet_touched[ids] = False

    # --- observations: the base velocities are the actor's (legged_gym's), no gait clock

    def frame_terms(self) -> tuple[ObsTerm, ...]:
        joints = Joints(self.robot.symmetry)
        return (
            ObsTerm(Field("base_lin_vel", Polar(), 2.0), lambda t: t.base_lin_vel, noise=0.2),
            ObsTerm(Field("base_ang_vel", Axial(), 0.25), lambda t: t.base_ang_vel, noise=0.05),
            ObsTerm(Field("projected_gravity", Polar()), lambda t: t.projected_gravity, noise=0.05),
            ObsTerm(
                Field("commands", VelocityCommand(), (2.0, 2.0, 0.25)),
                lambda _: self.commands.as_observation(self.heading),
            ),
            ObsTerm(Field("joint_pos", joints), lambda t: t.joint_pos - t.default_q, noise=0.01),
            ObsTerm(Field("joint_vel", joints, 0.05), lambda t: t.joint_vel, noise=0.075),
            ObsTerm(Field("last_action", joints), lambda t: t.actions),
        )

    @property
    def penalised_bodies(self) -> tuple[str, ...]:
        return self.robot.bodies("thigh", "calf")

    def privileged_terms(self) -> tuple[ObsTerm, ...]:
        return self.shared_privileged_terms(self.robot.bodies("base", "thigh", "calf", "foot"))

    # --- rewards

    def reward_terms(self) -> tuple[R.RewardTerm, ...]:
        w, Term = self.cfg.rewards, R.RewardTerm
        return (
            Term("tracking_lin_vel", w.tracking_lin_vel, self._tracking_lin_vel),
            Term("tracking_ang_vel", w.tracking_ang_vel, self._tracking_ang_vel),
            Term("feet_air_time", w.feet_air_time, self._feet_air_time),
            Term("lin_vel_z", w.lin_vel_z, lambda: self.base_lin_vel[:, 2] ** 2),
            Term("ang_vel_xy", w.ang_vel_xy, lambda: np.sum(self.base_ang_vel[:, :2] ** 2, axis=1)),
            Term("torques", w.torques, lambda: np.sum(self.torques**2, axis=1)),
            Term("dof_acc", w.dof_acc, lambda: R.dof_acc(self)),
            Term("action_rate", w.action_rate, lambda: R.action_rate(self)),
            Term("collision", w.collision, lambda: R.collision(self, self.penalised_bodies)),
            Term("dof_pos_limits", w.dof_pos_limits, lambda: R.dof_pos_limits(self)),
        )

    def _tracking_lin_vel(self) -> np.ndarray:
        err = self.commands.values[:, :2] - R.yaw_frame_velocity(self)
        return np.exp(-np.sum(err**2, axis=1) / self.cfg.tracking_sigma)

    def _tracking_ang_vel(self) -> np.ndarray:
        err = self.commands.yaw_rate(self.heading) - R.yaw_rate(self)
        return np.exp(-(err**2) / self.cfg.tracking_sigma)

    def pre_reward_update(self) -> None:
        super().pre_reward_update()
        self._track_feet_air()

    def _track_feet_air(self) -> None:
        """Each foot's time in the air and this step's touchdowns. A contact
        counts at this step or the last one (MuJoCo's contacts flicker on a
        landing foot)."""
        touching = self.contact(tuple(self.feet), 1.0)
        landed = touching | self.feet_touched
        self.feet_touched = touching
        self.feet_air += self.dt
        self.feet_landing = (self.feet_air > self.dt) & landed
        self.air_at_landing = np.where(self.feet_landing, self.feet_air, 0.0)
        self.feet_air[landed] = 0.0

    def _feet_air_time(self) -> np.ndarray:
        """At each foot's touchdown, its time in the air minus the target: long
        steps pay, shuffling costs."""
        paid = np.sum((self.air_at_landing - self.cfg.air_time_target) * self.feet_landing, axis=1)
        moving = np.linalg.norm(self.commands.values[:, :2], axis=1) > self.cfg.command_deadband
        return paid * moving

    # --- terminations: the trunk on the ground

    @property
    def banned_bodies(self) -> tuple[str, ...]:
        return self.robot.bodies("base")

    def termination_terms(self) -> dict[str, np.ndarray]:
        return {"contact": T.banned_contact(self, self.banned_bodies, ())}

    def mirror_task_state(self, src: np.ndarray, dst: np.ndarray) -> None:
        super().mirror_task_state(src, dst)
        self.feet_air[dst] = self.feet_air[src][:, self.leg_perm]
        self.feet_touched[dst] = self.feet_touched[src][:, self.leg_perm]
