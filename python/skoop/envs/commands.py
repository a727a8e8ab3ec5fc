"""Velocity-and-heading commands [v_x, v_y, heading] with their curriculum.

The yaw rate fed to the policy follows the heading error,
w_z = clip(0.5 * wrap(heading_cmd - heading), +-pi/4) * 2 (so at most pi/2 rad/s);
v_x is discretised to steps of 0.1.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from skoop.envs.rotations import wrap_to_pi


@dataclass
class CommandConfig:
    v_x: tuple[float, float] = (-0.3, 0.3)
    v_y: tuple[float, float] = (0.0, 0.0)
    heading_offset: tuple[float, float] = (-np.pi / 2, np.pi / 2)  # added to the current heading
    resample_s: float = 10.0
    v_x_step: float = 0.1
    curriculum: bool = True
    curriculum_step: float = 0.2  # range growth per promotion
    curriculum_limit: float = 1.0  # |v| never beyond this
    curriculum_threshold: float = 0.8  # fraction of the tracking reward's weight
    grow_lateral: bool = False  # the reference also grows the v_y range; off by default
    # evaluation: v_x, v_y and a heading offset, added to the current heading at
    # a reset and to the previous target at each resample (a turn every resample_s)
    fixed: tuple[float, float, float] | None = None


class HeadingCommands:
    def __init__(self, cfg: CommandConfig, num_envs: int, dt: float, rng: np.random.Generator):
        self.cfg, self.dt, self.rng = cfg, dt, rng
        self.v_x_range: list[float] = list(cfg.v_x)
        self.v_y_range: list[float] = list(cfg.v_y)
        self.values = np.zeros((num_envs, 3))  # v_x, v_y, heading target
        self.timer = np.zeros(num_envs)

    def sample(self, ids: np.ndarray, heading: np.ndarray, at_reset: bool = True) -> None:
        k = len(ids)
        if self.cfg.fixed is not None:
            vx, vy, off = self.cfg.fixed
            base = heading[ids] if at_reset else self.values[ids, 2]
            self.values[ids] = np.column_stack([np.full(k, vx), np.full(k, vy), wrap_to_pi(base + off)])
        else:
            (vx_lo, vx_hi), (vy_lo, vy_hi) = self.v_x_range, self.v_y_range
            vx_drawn = np.round(self.rng.uniform(vx_lo, vx_hi, k) / self.cfg.v_x_step) * self.cfg.v_x_step
            vy_drawn = self.rng.uniform(vy_lo, vy_hi, k)
            off_drawn = self.rng.uniform(*self.cfg.heading_offset, k)
            self.values[ids] = np.column_stack([vx_drawn, vy_drawn, wrap_to_pi(heading[ids] + off_drawn)])
        self.timer[ids] = 0.0

    def update(self, heading: np.ndarray) -> None:
        """Advance the timers; resample the commands whose time is up."""
        self.timer += self.dt
        # half a step of slack: summing dt in floating point must not delay a resample by a step
        due = np.flatnonzero(self.timer >= self.cfg.resample_s - self.dt / 2)
        if len(due):
            self.sample(due, heading, at_reset=False)

    def yaw_rate(self, heading: np.ndarray) -> np.ndarray:
        return np.clip(0.5 * wrap_to_pi(self.values[:, 2] - heading), -np.pi / 4, np.pi / 4) * 2.0

    def as_observation(self, heading: np.ndarray) -> np.ndarray:
        """[v_x, v_y, w_z] (TASKS.md order; the reference swapped v_x and v_y)."""
        return np.column_stack([self.values[:, 0], self.values[:, 1], self.yaw_rate(heading)])

    def promote(self, tracking_per_step: float, weight: float) -> bool:
        """Widen the ranges when tracking (mean reward per step of the resetting
        envs) is good; returns whether it did."""
        c = self.cfg
        if not c.curriculum or c.fixed is not None or tracking_per_step <= c.curriculum_threshold * weight:
            return False
        self.v_x_range = [
            max(self.v_x_range[0] - c.curriculum_step, -c.curriculum_limit),
            min(self.v_x_range[1] + c.curriculum_step, c.curriculum_limit),
        ]
        if c.grow_lateral:
            self.v_y_range = [
                max(self.v_y_range[0] - c.curriculum_step, -c.curriculum_limit),
                min(self.v_y_range[1] + c.curriculum_step, c.curriculum_limit),
            ]
        return True

    def mirror(self, src: np.ndarray, dst: np.ndarray) -> None:
        self.values[dst] = self.values[src] * np.array([1.0, -1.0, -1.0])
        self.timer[dst] = self.timer[src]
