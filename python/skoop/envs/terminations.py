"""Termination terms shared by the tasks (TASKS.md "Terminations"), vectorised
over envs, and the thresholds they use.

Each term takes the task and returns one bool per env: whether the episode
ends now for that reason. A task file says which terms end its episodes, on
which bodies (named through its robot's spec), with its TerminationConfig.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from skoop.envs.legged import LeggedTask


@dataclass
class TerminationConfig:
    """The reference's thresholds. "The window" is steps early_window_start to
    LeggedConfig.allow_contact_steps, while the robot gets up from its sitting
    start."""

    contact_force: float = 1.0  # N on a banned body
    joint_limit_margin: float = math.radians(5)  # rad short of a hard joint limit ...
    joint_limit_after_step: int = 3  # ... counts after this step
    early_window_start: int = 4
    rear_foot_height: float = 0.06  # m above the ground under it, in the window
    joint_jump: float = 0.3  # rad in one step, in the window


def banned_contact(t: LeggedTask, banned: tuple[str, ...], allowed_early: tuple[str, ...]) -> np.ndarray:
    """A banned body touches, unless within the first allow_contact_steps one of
    `allowed_early` (feet and rear calves, as the robot gets up) touches too."""
    force = t.cfg.terminations.contact_force
    early = t.episode_step <= t.cfg.allow_contact_steps
    touching = t.contact(banned, force).any(axis=1)
    allowed = t.contact(allowed_early, force).any(axis=1)
    return touching & ~(early & allowed)


def joint_limit(t: LeggedTask) -> np.ndarray:
    """A joint within the margin of its hard limit."""
    c = t.cfg.terminations
    lo, hi = t.q_limits
    near = (t.joint_pos < lo + c.joint_limit_margin) | (t.joint_pos > hi - c.joint_limit_margin)
    return near.any(axis=1) & (t.episode_step > c.joint_limit_after_step)


def _in_window(t: LeggedTask) -> np.ndarray:
    s = t.episode_step
    return (s >= t.cfg.terminations.early_window_start) & (s <= t.cfg.allow_contact_steps)


def rear_foot_up(t: LeggedTask) -> np.ndarray:
    """A rear foot lifted while the robot gets up (it must rise on planted feet)."""
    high = (t.foot_height[:, t.rear_ids] > t.cfg.terminations.rear_foot_height).any(axis=1)
    return high & _in_window(t)


def joint_jump(t: LeggedTask) -> np.ndarray:
    """A joint that moved more than the threshold in one step while getting up."""
    moved = np.abs(t.joint_pos - t.prev_joint_pos) > t.cfg.terminations.joint_jump
    return moved.any(axis=1) & _in_window(t)
