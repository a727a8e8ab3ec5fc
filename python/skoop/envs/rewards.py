"""Reward terms shared by the tasks (TASKS.md tables), vectorised over envs.

Each takes the task and returns one value per env, before its weight. The
task file says which terms it uses, with which weight and parameters.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from skoop.envs.rotations import rotate, wrap_to_pi

if TYPE_CHECKING:
    from skoop.envs.legged import LeggedTask
    from skoop.envs.tasks.stand_dance import StandDance


@dataclass(frozen=True)
class RewardTerm:
    """One term of a task's reward: its label (the cfg.rewards field its weight
    comes from, and the name it is logged under), its weight (multiplied by dt
    in the env; 0 disables it) and the function computing it per env."""

    name: str
    weight: float
    compute: Callable[[], np.ndarray]


FOOT_OFFSETS = {"FL": 0.5, "FR": 0.0, "RL": 0.0, "RR": 0.5}  # gait phase per foot: rear legs 180 deg apart


def foot_phases(t: LeggedTask) -> np.ndarray:
    """(N, legs) phase of each foot's gait cycle in [0, 1)."""
    return (t.gait_index[:, None] + np.array([FOOT_OFFSETS[leg] for leg in t.robot.legs])) % 1.0


def _normal_cdf(x: np.ndarray) -> np.ndarray:
    # Abramowitz & Stegun 7.1.26 (error < 1.5e-7): numpy has no erf, and this
    # keeps the env free of a scipy dependency
    z = np.abs(x) / np.sqrt(2.0)
    k = 1.0 / (1.0 + 0.3275911 * z)
    poly = k * (0.254829592 + k * (-0.284496736 + k * (1.421413741 + k * (-1.453152027 + k * 1.061405429))))
    erf = 1.0 - poly * np.exp(-z * z)
    return 0.5 * (1.0 + np.sign(x) * erf)


def desired_contact(t: LeggedTask, duty: float = 0.5, kappa: float = 0.07) -> np.ndarray:
    """Smoothed stance indicator per foot: 1 in the first `duty` of the cycle."""
    p = foot_phases(t)
    cdf = _normal_cdf
    return cdf(p / kappa) * (1 - cdf((p - duty) / kappa)) + cdf((p - 1) / kappa) * (1 - cdf((p - duty - 1) / kappa))


def upright_vector(t: LeggedTask, lean: float) -> np.ndarray:
    """The target direction of the body x axis: [lean, 0, 1] turned by the heading, normalised."""
    c, s = np.cos(t.heading), np.sin(t.heading)
    u = np.stack([lean * c, lean * s, np.ones_like(c)], axis=1)
    return u / np.linalg.norm(u, axis=1, keepdims=True)


def upright_cos(t: LeggedTask, lean: float) -> np.ndarray:
    return np.sum(t.body_x * upright_vector(t, lean), axis=1)


def stand_scale(t: LeggedTask, lean: float) -> np.ndarray:
    """is_stand x height_scale: tracking only counts while standing up on the rear legs."""
    is_stand = upright_cos(t, lean) > 0.9
    h = t.base_pos[:, 2] - t.rear_terrain_height()
    lo, hi = t.robot.upright.stand_low, t.robot.upright.stand_high
    return is_stand * (np.clip(h, lo, hi) - lo) / (hi - lo)


def yaw_frame_velocity(t: LeggedTask) -> np.ndarray:
    """(N, 2) horizontal base velocity in the frame turned by the heading: what v_x, v_y commands mean."""
    c, s = np.cos(t.heading), np.sin(t.heading)
    v = t.base_lin_vel_world
    return np.stack([c * v[:, 0] + s * v[:, 1], -s * v[:, 0] + c * v[:, 1]], axis=1)


def yaw_rate(t: LeggedTask) -> np.ndarray:
    """(N,) the base's angular velocity about world z: what a w_z command means."""
    return rotate(t.base_quat, t.base_ang_vel)[:, 2]


def tracking_lin_vel(t: StandDance, lean: float) -> np.ndarray:
    err = t.commands.values[:, :2] - yaw_frame_velocity(t)
    return np.exp(-np.sum(err**2, axis=1) / 0.05) * stand_scale(t, lean)


def tracking_ang_vel(t: StandDance, lean: float) -> np.ndarray:
    err = wrap_to_pi(t.commands.values[:, 2] - t.heading) / np.pi
    return np.exp(-(err**2) / 0.05) * stand_scale(t, lean)


def upright(t: LeggedTask, lean: float) -> np.ndarray:
    return (0.5 * upright_cos(t, lean) + 0.5) ** 2


def tilt_rate(t: LeggedTask, lean: float, gate_cos: float) -> np.ndarray:
    """Squared rate at which the body tilts (world-horizontal angular velocity),
    counted within acos(gate_cos) of the upright direction only, so that rising
    stays free and stopping at the top is what it asks for. Not in the paper."""
    w = rotate(t.base_quat, t.base_ang_vel)
    return np.sum(w[:, :2] ** 2, axis=1) * (upright_cos(t, lean) > gate_cos)


def com_over_feet(t: LeggedTask, lean: float, width: float, gate_cos: float) -> np.ndarray:
    """exp(-(d / width)^2), d the horizontal distance of the robot's centre of
    mass from the midpoint of its rear feet: the one place where standing on
    them is at rest. Counted within acos(gate_cos) of the upright direction
    only. Not in the paper."""
    d = t.robot_com()[:, :2] - t.foot_pos[:, t.rear_ids, :2].mean(axis=1)
    return np.exp(-np.sum(d**2, axis=1) / width**2) * (upright_cos(t, lean) > gate_cos)


def lift_up_linear(t: LeggedTask, relative_to_feet: bool = True) -> np.ndarray:
    h = t.base_pos[:, 2] - (t.rear_terrain_height() if relative_to_feet else 0.0)
    lo, hi = t.robot.upright.lift_low, t.robot.upright.lift_target
    return np.clip((h - lo) / (hi - lo), 0.0, 1.0)


def feet_slip(t: LeggedTask) -> np.ndarray:
    near = t.foot_height < 0.03
    slip = np.sum(t.foot_vel[..., :2] ** 2, axis=2) + (t.foot_angvel[..., 2] / np.pi) ** 2
    return np.sum(near * slip, axis=1)


def swing_profile(t: LeggedTask) -> np.ndarray:
    """(N, rear legs) the reference's swing-height profile: 0 in stance (the
    first half of a foot's cycle), rising to 1 at three quarters and back to 0."""
    p = foot_phases(t)[:, t.rear_ids]
    return 1.0 - np.abs(1.0 - 2.0 * np.clip(2.0 * p - 1.0, 0.0, 1.0))


def feet_clearance(t: LeggedTask) -> np.ndarray:
    """Rear feet follow a swing-height profile while they should be in the air."""
    rear = t.rear_ids
    target = 0.05 * swing_profile(t) + 0.02
    err = (target - t.foot_height[:, rear]) ** 2 * (1.0 - desired_contact(t)[:, rear])
    return np.sum(err, axis=1) * (t.episode_step > t.cfg.allow_contact_steps)


def collision(t: LeggedTask, bodies: tuple[str, ...]) -> np.ndarray:
    return np.sum(t.contact(bodies, 0.1), axis=1) * (t.episode_step > t.cfg.allow_contact_steps)


def torque_limits(t: LeggedTask) -> np.ndarray:
    return np.sum(np.clip(np.abs(t.torques) - 0.5 * t.robot.joint_torque_limits, 0.0, None), axis=1)


def rear_air(t: LeggedTask) -> np.ndarray:
    # touching means 1 N here (the reference's rule), 0.1 N in collision
    feet = t.contact(tuple(f"{leg}_foot" for leg in t.rear_legs), 1.0)
    calves = t.contact(tuple(f"{leg}_calf" for leg in t.rear_legs), 1.0)
    return np.all(~feet, axis=1) + np.sum(calves & ~feet, axis=1)


def action_rate(t: LeggedTask) -> np.ndarray:
    return np.sum((t.last_actions - t.actions) ** 2, axis=1)


def action_q_diff(t: LeggedTask) -> np.ndarray:
    target = t.default_q + t.robot.action_scale * t.actions
    return np.sum((target - t.joint_pos) ** 2, axis=1) * (t.episode_step <= t.cfg.allow_contact_steps)


def dof_vel(t: LeggedTask) -> np.ndarray:
    return np.sum(t.joint_vel**2, axis=1)


def dof_acc(t: LeggedTask) -> np.ndarray:
    return np.sum(((t.joint_vel - t.last_joint_vel) / t.dt) ** 2, axis=1)


def dof_pos_limits(t: LeggedTask) -> np.ndarray:
    lo, hi = t.q_soft_limits
    return np.sum(np.clip(lo - t.joint_pos, 0.0, None) + np.clip(t.joint_pos - hi, 0.0, None), axis=1)


def foot_shift(t: LeggedTask) -> np.ndarray:
    """Steps 1 to allow_contact_steps - 1 (the reference's `<`): the rear feet's
    mean distance from where the first step left them, held 2 cm above the
    ground under them, plus the front feet's mean backward-and-sideways drift
    (the length of the two together)."""
    rear, front = t.rear_ids, t.front_ids
    offset = t.foot_pos[:, rear] - t.first_foot_pos[:, rear]
    offset[..., 2] = t.foot_height[:, rear] - 0.02  # height above the ground under the foot
    rear_shift = np.linalg.norm(offset, axis=2).mean(axis=1)
    back = np.clip(t.first_foot_pos[:, front, 0] - t.foot_pos[:, front, 0], 0.0, None)
    side = np.abs(t.foot_pos[:, front, 1] - t.first_foot_pos[:, front, 1])
    front_shift = np.hypot(back, side).mean(axis=1)
    return (rear_shift + front_shift) * (t.episode_step < t.cfg.allow_contact_steps)


def shared_penalties(
    t: LeggedTask, penalised: tuple[str, ...], swing_profile: Callable[[], np.ndarray] | None = None
) -> tuple[RewardTerm, ...]:
    """The penalties of PenaltyWeights, weighted by the task's cfg.rewards, for
    its reward_terms (the collision count over `penalised`); a task whose rear
    feet follow another swing profile passes its own feet_clearance as `swing_profile`."""
    w = t.cfg.rewards
    return (
        RewardTerm("feet_slip", w.feet_slip, lambda: feet_slip(t)),
        RewardTerm("feet_clearance", w.feet_clearance, swing_profile or (lambda: feet_clearance(t))),
        RewardTerm("collision", w.collision, lambda: collision(t, penalised)),
        RewardTerm("torque_limits", w.torque_limits, lambda: torque_limits(t)),
        RewardTerm("rear_air", w.rear_air, lambda: rear_air(t)),
        RewardTerm("action_rate", w.action_rate, lambda: action_rate(t)),
        RewardTerm("action_q_diff", w.action_q_diff, lambda: action_q_diff(t)),
        RewardTerm("dof_vel", w.dof_vel, lambda: dof_vel(t)),
        RewardTerm("dof_acc", w.dof_acc, lambda: dof_acc(t)),
        RewardTerm("dof_pos_limits", w.dof_pos_limits, lambda: dof_pos_limits(t)),
        RewardTerm("foot_shift", w.foot_shift, lambda: foot_shift(t)),
    )
