"""Batched MuJoCo quadruped environments (CPU, multi-threaded) and their tasks.

``make_task("stand-dance")`` builds a task with its default configuration;
``RslRlVecEnv(task, device)`` adapts it to rsl-rl-lib.
"""

from __future__ import annotations

from skoop.envs.config import LeggedConfig
from skoop.envs.legged import LeggedTask
from skoop.envs.tasks.push_door import PushDoor, PushDoorConfig
from skoop.envs.tasks.stand_dance import StandDance, StandDanceConfig
from skoop.envs.tasks.walk_flat import WalkFlat, WalkFlatConfig
from skoop.envs.tasks.walk_slope import WalkSlope, WalkSlopeConfig
from skoop.envs.vec_env import RslRlVecEnv
from skoop.robots import get_robot

TASKS: dict[str, tuple[type[LeggedTask], type[LeggedConfig]]] = {
    "stand-dance": (StandDance, StandDanceConfig),
    "walk-slope": (WalkSlope, WalkSlopeConfig),
    "push-door": (PushDoor, PushDoorConfig),
    # not a task of the paper: four-legged walking, a check that skoop learns locomotion at CPU scale
    "walk-flat": (WalkFlat, WalkFlatConfig),
}


def task_entry(name: str) -> tuple[type[LeggedTask], type[LeggedConfig]]:
    """The task class and its config class, or a KeyError naming the known tasks."""
    if name not in TASKS:
        raise KeyError(f"unknown task {name!r}; known tasks: {sorted(TASKS)}")
    return TASKS[name]


def task_config(name: str) -> LeggedConfig:
    """The default configuration of task `name`."""
    return task_entry(name)[1]()


def make_task(name: str, cfg: LeggedConfig | None = None, robot: str = "cyberdog2") -> LeggedTask:
    cls, cfg_cls = task_entry(name)
    cfg = cfg if cfg is not None else cfg_cls()
    if not isinstance(cfg, cfg_cls):
        raise TypeError(f"task {name!r} needs a {cfg_cls.__name__}, got {type(cfg).__name__}")
    return cls(cfg, get_robot(robot))


__all__ = ["TASKS", "LeggedConfig", "LeggedTask", "RslRlVecEnv", "make_task", "task_config", "task_entry"]
