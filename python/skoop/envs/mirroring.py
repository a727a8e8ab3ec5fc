"""The sagittal mirror of a task's envs (TASKS.md "Symmetry of the robot"):
the exact left/right image of their simulation state, physical parameters,
action and observation histories and task state. The symmetry check steps an
env and its mirror side by side; the reflection itself comes from the robot's
declared joint symmetry and the task's `mirror_task_state`."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from skoop.envs import rotations as rot

if TYPE_CHECKING:
    from skoop.envs.legged import LeggedTask

FLIP_Y = np.array([1.0, -1.0, 1.0])  # polar vectors in the x-z mirror plane
FLIP_AXIAL = np.array([-1.0, 1.0, -1.0])  # axial vectors (angular velocities)


def mirror_world_points(p: np.ndarray) -> np.ndarray:
    """World points mirrored through the env's x-z plane (y -> -y about the origin)."""
    return p * FLIP_Y


def mirrored_state(task: LeggedTask, qpos: np.ndarray, qvel: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The sagittal mirror of simulation states (rows of qpos, qvel)."""
    jp, js, nj = task.joint_perm, task.joint_signs, task.nj
    qpos, qvel = qpos.copy(), qvel.copy()
    qpos[:, :3] = mirror_world_points(qpos[:, :3])
    qpos[:, 3:7] = rot.mirror_quat_sagittal(qpos[:, 3:7])
    qpos[:, 7 : 7 + nj] = qpos[:, 7 : 7 + nj][:, jp] * js
    qvel[:, :3] = qvel[:, :3] * FLIP_Y
    qvel[:, 3:6] = qvel[:, 3:6] * FLIP_AXIAL  # in the body frame
    qvel[:, 6 : 6 + nj] = qvel[:, 6 : 6 + nj][:, jp] * js
    # the rest of qpos and qvel (a door's hinge) is its own mirror in every task here
    return qpos, qvel


def mirror_env(task: LeggedTask, src: np.ndarray, dst: np.ndarray) -> None:
    """Make envs `dst` the exact sagittal mirror of envs `src`: physical
    parameters, simulation state, action history and task state."""
    jp, js, lp = task.joint_perm, task.joint_signs, task.leg_perm
    task.physical.mirror(src, dst, jp, task.body_perm)
    for gains in (task.kp_factor, task.kd_factor):
        gains[dst] = gains[src][:, jp]
    task.mirror_task_state(src, dst)  # task parameters too, before they are applied
    task._apply_physical_parameters()
    task._apply_gains(dst)
    q_src, v_src = task.sim.qpos[src].copy(), task.sim.qvel[src].copy()
    qpos, qvel = mirrored_state(task, q_src, v_src)
    # both halves restart from the same solver state (a cold warm start) and current sensors
    task.sim.set_state(src, q_src, v_src)
    task.sim.set_state(dst, qpos, qvel)
    for name in ("actions", "last_actions", "older_actions", "last_joint_vel"):
        getattr(task, name)[dst] = getattr(task, name)[src][:, jp] * js
    task.episode_step[dst] = task.episode_step[src]
    task.gait_index[dst] = (task.gait_index[src] + 0.5) % 1.0  # left and right gait phases swap
    task.first_foot_pos[dst] = mirror_world_points(task.first_foot_pos[src][:, lp])
    task.start_pos[dst] = mirror_world_points(task.start_pos[src])
    for sums in task.metric_sums.values():
        sums[dst] = sums[src]
    task.prev_joint_pos[dst] = task.prev_joint_pos[src][:, jp] * js
    task._refresh()
    # the history holds past frames: mirror them with the frame's representation
    task.history[dst] = task._frame_rep.act(1, task.history[src])
