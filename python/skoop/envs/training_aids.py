"""Three CPU training aids, off in the paper's presets and never on in
evaluation, because they change the task (docs/bipedal-tasks.md):

- `Assist` (LeggedConfig.assist, AssistConfig): a PD torque on the trunk
  toward the task's upright direction near upright, with a scale that adapts
  to the episode lengths;
- `GravityRelief` (LeggedConfig.gravity_relief, GravityReliefConfig): lower
  gravity, with a scale that adapts the same way;
- `restart_from_standing` (LeggedConfig.restart_from_standing): a share of
  the resets continue from a copy of a random env standing on its rear legs.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from skoop.envs import rotations as rot
from skoop.envs.config import AssistConfig, GravityReliefConfig

if TYPE_CHECKING:
    from skoop.envs.legged import LeggedTask

#: "standing on the rear legs" for restarts: the body x axis within ~25 deg of vertical
STANDING_BODY_X_Z = 0.9


class AdaptiveScale:
    """An aid's strength in [0, 1], 1 at the start, adapted to the episode
    lengths by its config's rule (every_steps, step, lower_above, raise_below);
    kept in checkpoints by the task."""

    def __init__(self, cfg: AssistConfig | GravityReliefConfig, on: bool):
        if cfg.every_steps < 1 or not 0 <= cfg.step <= 1 or not 0 <= cfg.raise_below <= cfg.lower_above <= 1:
            raise ValueError(
                f"{type(cfg).__name__} needs every_steps >= 1, step in [0, 1] and "
                f"0 <= raise_below <= lower_above <= 1, got {cfg}"
            )
        self.cfg = cfg
        self.on = on
        self.scale = 1.0 if on else 0.0
        self._ended = np.zeros(2)  # episodes ended and their steps since the last check

    def adapt(self, task: LeggedTask, ids: np.ndarray) -> None:
        """The rule, given the envs whose episodes end now."""
        a = self.cfg
        self._ended += [len(ids), float(np.sum(task.episode_step[ids]))]
        if task.common_step % a.every_steps:
            return
        ended = task.rank_sum(self._ended)  # the episodes of every rank's envs
        if ended[0] == 0:
            return
        share = ended[1] / ended[0] / task.max_episode_length
        if share > a.lower_above:
            self.scale = max(0.0, self.scale - a.step)
        elif share < a.raise_below:
            self.scale = min(1.0, self.scale + a.step)
        self._ended[:] = 0.0


class Assist(AdaptiveScale):
    """The trunk torque, scaled."""

    cfg: AssistConfig

    def __init__(self, cfg: AssistConfig, eval_mode: bool):
        if min(cfg.kp, cfg.kd) < 0:
            raise ValueError(f"assist needs kp, kd >= 0, got {cfg}")
        super().__init__(cfg, bool(cfg.kp or cfg.kd) and not eval_mode)

    def apply(self, task: LeggedTask) -> None:
        """Set the trunk torque for the coming control step (world frame)."""
        if not self.on:
            return
        a = self.cfg
        u = task.upright_direction()
        tilt = np.cross(task.body_x, u)  # about the axis that turns x toward u; |.| = sin(angle)
        w = rot.rotate(task.base_quat, task.base_ang_vel)
        w_tilt = w - np.sum(w * u, axis=1, keepdims=True) * u
        near = np.sum(task.body_x * u, axis=1, keepdims=True) > a.gate_cos
        task.sim.xfrc_applied[:, task.base_id, 3:6] = near * self.scale * (a.kp * tilt - a.kd * w_tilt)


class GravityRelief(AdaptiveScale):
    """Every env's gravity, (1 - share x scale) x the model's."""

    cfg: GravityReliefConfig

    def __init__(self, cfg: GravityReliefConfig, eval_mode: bool):
        if not 0 <= cfg.share < 1:
            raise ValueError(f"gravity_relief.share is the part of gravity removed, in [0, 1), got {cfg.share}")
        super().__init__(cfg, cfg.share > 0 and not eval_mode)

    @property
    def factor(self) -> float:
        """The part of the model's gravity the envs feel now."""
        return 1.0 - self.cfg.share * self.scale

    def apply(self, task: LeggedTask) -> None:
        """Give the sim the current gravity for the coming control step."""
        if self.on:
            task.sim.expand("opt.gravity")[:] = self.factor * task.model.opt.gravity


def restart_from_standing(task: LeggedTask, ids: np.ndarray) -> None:
    """Some of the just-reset envs `ids` become copies of random envs that are
    past their first steps and stand up; each keeps its own physical
    parameters and draws its own commands."""
    share = task.cfg.restart_from_standing
    if share <= 0 or task.cfg.eval_mode or len(ids) == 0:
        return
    candidates = (task.episode_step > task.cfg.allow_contact_steps) & (task.body_x[:, 2] > STANDING_BODY_X_Z)
    candidates[ids] = False
    pool = np.flatnonzero(candidates)
    dst = ids[task.rng.random(len(ids)) < share]
    if len(pool) == 0 or len(dst) == 0:
        return
    src = pool[task.rng.integers(len(pool), size=len(dst))]
    task.sim.set_state(dst, task.sim.qpos[src].copy(), task.sim.qvel[src].copy())
    for name in (
        "actions",
        "last_actions",
        "older_actions",
        "last_joint_vel",
        "prev_joint_pos",
        "first_foot_pos",
        "start_pos",
        "history",
    ):
        getattr(task, name)[dst] = getattr(task, name)[src]
    task.episode_step[dst] = task.episode_step[src]
    task.gait_index[dst] = task.gait_index[src]
    task._refresh()
    task.reset_task(dst)  # commands relative to the copied heading
    task.restarted[dst] = True
