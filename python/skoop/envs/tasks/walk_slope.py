"""Walk slope: walk forward on the rear legs over flat ground or up a ramp
(TASKS.md "Walk slope"): v_x in [0.15, 0.3], heading +-0.1 pi, slopes up to
0.2 (rise over run) in 6 levels with a terrain curriculum.

Every env has its own terrain: flat, or a ramp starting 0.5 m ahead of the
spawn point whose slope is 0.2 level / 5. The ramp is a box on a mocap body,
so its pose (hence the slope) is per-env state, not a per-env model, and each
env's terrain stays symmetric about its own x-z plane.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import mujoco
import numpy as np

from skoop.envs.commands import CommandConfig
from skoop.envs.legged import add_floor
from skoop.envs.tasks.stand_dance import StandDance, StandDanceConfig, StandDanceRewards

# The reference's ramps start 2 m into a tile whose spawn point is 1.5 m in: 0.5 m ahead.
RAMP_START_X = 0.5
RAMP_LENGTH, RAMP_WIDTH, RAMP_THICKNESS = 12.0, 8.0, 1.0


@dataclass
class WalkSlopeRewards(StandDanceRewards):
    tracking_lin_vel: float = 1.2
    tracking_ang_vel: float = 0.5
    upright: float = 1.0
    lift_up_linear: float = 0.5


@dataclass
class TerrainConfig:
    levels: int = 6
    max_slope: float = 0.2  # rise over run at the top level
    ramp_fraction: float = 0.5  # the rest of the envs walk on flat ground
    max_initial_level: int = 2
    promote_distance: float = 1.5  # m travelled to move up a level
    curriculum: bool = True
    spawn_height: float = 0.18  # base z at reset (TASKS.md: 0.18 on the slope)


@dataclass
class WalkSlopeConfig(StandDanceConfig):
    rewards: WalkSlopeRewards = field(default_factory=WalkSlopeRewards)
    commands: CommandConfig = field(
        # no command curriculum: TASKS.md gives walk slope none, and the reference's
        # +-0.2 steps would widen v_x to [-0.05, 0.5], backwards up a ramp
        default_factory=lambda: CommandConfig(
            v_x=(0.15, 0.3), heading_offset=(-0.1 * np.pi, 0.1 * np.pi), curriculum=False
        )
    )
    terrain: TerrainConfig = field(default_factory=TerrainConfig)
    upright_lean: float = 0.4


class WalkSlope(StandDance):
    cfg: WalkSlopeConfig
    restarts_supported = False  # each env's robot stands on its own ramp

    def build_scene(self, spec: mujoco.MjSpec) -> None:
        add_floor(spec)
        ramp = spec.worldbody.add_body(name="ramp", mocap=True, pos=[0, 0, -10])
        ramp.add_geom(
            name="ramp",
            type=mujoco.mjtGeom.mjGEOM_BOX,
            size=[RAMP_LENGTH / 2, RAMP_WIDTH / 2, RAMP_THICKNESS / 2],
            contype=1,
            conaffinity=2,
            rgba=[0.55, 0.5, 0.45, 1],
        )

    def _allocate(self) -> None:
        super()._allocate()
        n, t = self.num_envs, self.cfg.terrain
        self.on_ramp = np.zeros(n, dtype=bool)
        self.on_ramp[: int(round(t.ramp_fraction * n))] = True
        self.level = self.rng.integers(0, t.max_initial_level + 1, n)

    @property
    def slope(self) -> np.ndarray:
        t = self.cfg.terrain
        return np.where(self.on_ramp, t.max_slope * self.level / max(t.levels - 1, 1), 0.0)

    def _place_ramps(self, ids: np.ndarray) -> None:
        """Mocap pose of each env's ramp: its top face rises from (RAMP_START_X, 0, 0) at the env's slope."""
        theta = np.arctan(self.slope[ids])
        half = RAMP_LENGTH / 2
        top = np.stack([RAMP_START_X + half * np.cos(theta), np.zeros_like(theta), half * np.sin(theta)], axis=1)
        normal = np.stack([-np.sin(theta), np.zeros_like(theta), np.cos(theta)], axis=1)
        pos = top - RAMP_THICKNESS / 2 * normal
        flat = self.slope[ids] == 0
        pos[flat] = [0.0, 0.0, -10.0]  # flat terrain: the ramp is out of the way
        mocap_pos, mocap_quat = self.sim.mocap_pos, self.sim.mocap_quat
        assert mocap_pos is not None and mocap_quat is not None  # the ramp is a mocap body
        mocap_pos[ids] = pos[:, None, :]
        # a rotation of -theta about y lifts the box's +x end
        mocap_quat[ids] = np.stack(
            [np.cos(-theta / 2), np.zeros_like(theta), np.sin(-theta / 2), np.zeros_like(theta)], axis=1
        )[:, None, :]

    def terrain_height(self, xy: np.ndarray) -> np.ndarray:
        slope = self.slope.reshape((-1,) + (1,) * (xy.ndim - 2))
        return slope * np.clip(xy[..., 0] - RAMP_START_X, 0.0, None)

    def initial_base_height(self) -> float:
        return max(self.cfg.terrain.spawn_height, self.start_height)

    def reset_task(self, ids: np.ndarray) -> None:
        super().reset_task(ids)
        self._place_ramps(ids)

    def update_curricula(self, ids: np.ndarray, log: dict) -> None:
        super().update_curricula(ids, log)
        if len(ids) == 0:  # each env's own level: nothing to decide
            return
        t = self.cfg.terrain
        if t.curriculum and not self.cfg.eval_mode:
            travelled = np.linalg.norm(self.base_pos[ids, :2] - self.start_pos[ids, :2], axis=1)
            commanded = 0.5 * np.abs(self.commands.values[ids, 0]) * self.cfg.episode_length_s
            up = travelled > t.promote_distance
            down = (travelled < commanded) & (self.episode_step[ids] > 100) & ~up
            level = np.maximum(self.level[ids] + up - down, 0)
            solved = level >= t.levels  # the reference sends these to a random level, not back to the top
            level[solved] = self.rng.integers(0, t.levels, int(solved.sum()))
            self.level[ids] = level
        log["curriculum/terrain_level"] = float(np.mean(self.level[self.on_ramp])) if self.on_ramp.any() else 0.0

    def mirror_task_state(self, src: np.ndarray, dst: np.ndarray) -> None:
        super().mirror_task_state(src, dst)
        self.on_ramp[dst], self.level[dst] = self.on_ramp[src], self.level[src]
        self._place_ramps(dst)

    per_env_state = ("level",)

    def training_state(self) -> dict:
        return super().training_state() | {"level": self.level.copy()}

    def load_training_state(self, state: dict) -> None:
        super().load_training_state(state)
        if len(state["level"]) != self.num_envs:
            raise ValueError(f"saved terrain levels are for {len(state['level'])} envs, not {self.num_envs}")
        self.level[:] = state["level"]
