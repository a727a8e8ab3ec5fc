"""Stand dance: stand up on the rear legs and follow velocity and heading
commands while stepping in place (TASKS.md "Common to stand dance and walk
slope", "Stand dance specifics"). Flat ground."""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from skoop.envs import rewards as R
from skoop.envs import terminations as T
from skoop.envs.commands import CommandConfig, HeadingCommands
from skoop.envs.config import LeggedConfig, PenaltyWeights
from skoop.envs.legged import LeggedTask, ObsTerm
from skoop.symmetry import Field, Joints, Named, Polar, VelocityCommand


@dataclass
class StandDanceRewards(PenaltyWeights):
    """Weights (multiplied by dt in the env); 0 disables a term."""

    tracking_lin_vel: float = 0.8
    tracking_ang_vel: float = 0.5
    upright: float = 1.2
    lift_up_linear: float = 0.8
    # not in the paper (a named task change, off in its presets): a penalty on
    # tilting near upright, for learning balance at CPU scale (docs/bipedal-tasks.md)
    tilt_rate: float = 0.0
    # not in the paper either (a named task change, off in its presets): pay for
    # the centre of mass over the rear feet near upright (docs/bipedal-tasks.md)
    com_over_feet: float = 0.0


@dataclass
class StandDanceConfig(LeggedConfig):
    rewards: StandDanceRewards = field(default_factory=StandDanceRewards)
    commands: CommandConfig = field(default_factory=CommandConfig)
    upright_lean: float = 0.2  # the body x axis should point along [0.2, 0, 1]
    tilt_rate_gate_cos: float = 0.7  # tilt_rate counts within ~45 deg of upright
    com_over_feet_width: float = 0.05  # m: com_over_feet pays exp(-(d / width)^2)
    com_over_feet_gate_cos: float = 0.7  # com_over_feet counts within ~45 deg of upright

    def mirrored(self) -> StandDanceConfig:
        """The mirrored task: fixed commands mirrored (v_y and the heading offset
        negated); drawn commands come from symmetric ranges already."""
        fixed = self.commands.fixed
        if fixed is None:
            return replace(self)
        vx, vy, off = fixed
        return replace(self, commands=replace(self.commands, fixed=(vx, -vy, -off)))


class StandDance(LeggedTask):
    cfg: StandDanceConfig
    restarts_supported = True  # one plane, no per-env objects

    def _allocate(self) -> None:
        super()._allocate()
        # before the first reset draws commands; from their own random stream
        self.commands = HeadingCommands(
            self.cfg.commands, self.num_envs, self.dt, np.random.default_rng([self.cfg.seed, 1])
        )

    # --- observations: declared once; the policy history and its symmetry follow

    def frame_terms(self) -> tuple[ObsTerm, ...]:
        joints = Joints(self.robot.symmetry)
        return (
            ObsTerm(Field("projected_gravity", Polar()), lambda t: t.projected_gravity, noise=0.05),
            ObsTerm(Field("projected_forward", Polar()), lambda t: t.projected_forward, noise=0.05),
            ObsTerm(
                Field("commands", VelocityCommand(), (2.0, 2.0, 0.25)),
                lambda _: self.commands.as_observation(self.heading),
            ),
            ObsTerm(Field("joint_pos", joints), lambda t: t.joint_pos - t.default_q, noise=0.01),
            ObsTerm(Field("joint_vel", joints, self.cfg.joint_vel_scale), lambda t: t.joint_vel),
            ObsTerm(Field("last_action", joints), lambda t: t.actions),
            ObsTerm(
                Field("rear_clock", Named(self.rear_legs)),
                lambda t: np.sin(2 * np.pi * R.foot_phases(t)[:, t.rear_ids]),
            ),
        )

    @property
    def penalised_bodies(self) -> tuple[str, ...]:
        """Bodies whose contacts the critic sees and the collision term counts."""
        return self.robot.bodies("base", "thigh", "calf", "front foot")

    def privileged_terms(self) -> tuple[ObsTerm, ...]:
        return self.shared_privileged_terms(self.penalised_bodies)

    def upright_direction(self) -> np.ndarray:
        return R.upright_vector(self, self.cfg.upright_lean)

    # --- rewards

    def reward_terms(self) -> tuple[R.RewardTerm, ...]:
        lean, w, Term = self.cfg.upright_lean, self.cfg.rewards, R.RewardTerm
        return (
            Term("tracking_lin_vel", w.tracking_lin_vel, lambda: R.tracking_lin_vel(self, lean)),
            Term("tracking_ang_vel", w.tracking_ang_vel, lambda: R.tracking_ang_vel(self, lean)),
            Term("upright", w.upright, lambda: R.upright(self, lean)),
            Term("lift_up_linear", w.lift_up_linear, lambda: R.lift_up_linear(self)),
            Term("tilt_rate", w.tilt_rate, lambda: R.tilt_rate(self, lean, self.cfg.tilt_rate_gate_cos)),
            Term(
                "com_over_feet",
                w.com_over_feet,
                lambda: R.com_over_feet(self, lean, self.cfg.com_over_feet_width, self.cfg.com_over_feet_gate_cos),
            ),
            *R.shared_penalties(self, self.penalised_bodies),
        )

    # --- terminations (TASKS.md): contact on the base, thighs, front calves or
    # front feet; a joint at its limit; lifting a rear foot or jerking a joint
    # while getting up

    @property
    def banned_bodies(self) -> tuple[str, ...]:
        return self.robot.bodies("base", "thigh", "front calf", "front foot")

    def termination_terms(self) -> dict[str, np.ndarray]:
        return {
            "contact": T.banned_contact(self, self.banned_bodies, self.robot.bodies("foot", "rear calf")),
            "joint_limit": T.joint_limit(self),
            "rear_foot_up": T.rear_foot_up(self),
            "joint_jump": T.joint_jump(self),
        }

    # --- commands and their curriculum

    def reset_task(self, ids: np.ndarray) -> None:
        self.commands.sample(ids, self.heading)

    def pre_reward_update(self) -> None:
        self.commands.update(self.heading)

    def step_metrics(self) -> dict[str, np.ndarray]:
        """Adds the command-tracking errors: squared v_xy error in the yaw frame
        and squared yaw-rate error against the commanded w_z (sim-to-sim metrics)."""
        v_yaw = R.yaw_frame_velocity(self)
        return super().step_metrics() | {
            "v_xy_sq_error": np.sum((self.commands.values[:, :2] - v_yaw) ** 2, axis=1),
            "w_z_sq_error": (self.commands.yaw_rate(self.heading) - R.yaw_rate(self)) ** 2,
        }

    def update_curricula(self, ids: np.ndarray, log: dict) -> None:
        if self.cfg.eval_mode or self.common_step % self.max_episode_length:
            return
        w = self.cfg.rewards.tracking_lin_vel
        if w > 0 and "tracking_lin_vel" in self.episode_sums:
            tracking = self.mean_over_ranks(self.episode_sums["tracking_lin_vel"][ids])
            if tracking is not None:
                # per step of a whole episode, as the reference: short episodes do not promote
                per_step = tracking / self.max_episode_length
                self.commands.promote(per_step / self.dt, w)
        if len(ids):
            log["curriculum/v_x_max"] = self.commands.v_x_range[1]

    def mirror_task_state(self, src: np.ndarray, dst: np.ndarray) -> None:
        self.commands.mirror(src, dst)

    def training_state(self) -> dict:
        return super().training_state() | {
            "v_x_range": list(self.commands.v_x_range),
            "v_y_range": list(self.commands.v_y_range),
        }

    def load_training_state(self, state: dict) -> None:
        super().load_training_state(state)
        self.commands.v_x_range, self.commands.v_y_range = list(state["v_x_range"]), list(state["v_y_range"])
