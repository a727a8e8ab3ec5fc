"""Two CPU training aids, off in the paper's presets and never on in
evaluation, because they change the task (README "What was tried"):

- `Assist` (LeggedConfig.assist, AssistConfig): a PD torque on the trunk
  toward the task's upright direction near upright, with a scale that adapts
  to the episode lengths;
- `restart_from_standing` (LeggedConfig.restart_from_standing): a share of
  the resets continue from a copy of a random env standing on its rear legs.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from skoop.envs import rotations as rot
from skoop.envs.config import AssistConfig

if TYPE_CHECKING:
    from skoop.envs.legged import LeggedTask

#: "standing on the rear legs" for restarts: the body x axis within ~25 deg of vertical
STANDING_BODY_X_Z = 0.9


class Assist:
    """The trunk torque and its adaptive scale (kept in checkpoints as the task's assist_scale)."""

    def __init__(self, cfg: AssistConfig, eval_mode: bool):
        self.cfg = cfg
        self.on = bool(cfg.kp or cfg.kd) and not eval_mode
        self.scale = 1.0 if self.on else 0.0
        self._ended = np.zeros(2)  # episodes ended and their steps since the last check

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

    def adapt(self, task: LeggedTask, ids: np.ndarray) -> None:
        """AssistConfig's rule, given the envs whose episodes end now."""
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
