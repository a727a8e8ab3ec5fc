"""Environment throughput against the raw physics ceiling, in the same run.

End-to-end env-steps/s of a task with random actions (physics, actuation lag,
observations, rewards, terminations, resets) against the same scene stepped
by MuJoCo's batch alone (4 sub-steps, the same threads, random targets).
Run with ``skoop bench env``.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from skoop.bench.common import Result
from skoop.envs import LeggedTask, make_task, task_config
from skoop.envs.sim import BatchedSim


@dataclass(frozen=True)
class Sizes:
    task: str = "stand-dance"
    robot: str = "cyberdog2"
    num_envs: tuple[int, ...] = (256, 1024)
    steps: int = 200

    @classmethod
    def quick(cls) -> Sizes:
        return cls(num_envs=(32,), steps=20)


def bench_task(name: str, num_envs: int, seed: int, threads: int, robot: str = "cyberdog2") -> LeggedTask:
    """The benchmarked task at its default configuration."""
    cfg = dataclasses.replace(task_config(name), num_envs=num_envs, seed=seed, sim_threads=threads)
    return make_task(name, cfg, robot)


def raw_physics_seconds(task: LeggedTask, actions: np.ndarray, threads: int) -> float:
    """Seconds per policy step of the task's scene stepped by mujoco.batch alone
    (decimation sub-steps, same threads) from the task's current state, with
    the position targets of `actions` (steps, num_envs, joints): the ceiling."""
    sim = BatchedSim(task.model, task.num_envs, threads)
    sim.set_state(np.arange(task.num_envs), task.sim.qpos.copy(), task.sim.qvel.copy())
    targets = task.default_q + task.robot.action_scale * actions
    nstep = task.cfg.control.decimation
    sim.batch.step(nstep=nstep)
    t0 = time.perf_counter()
    for q in targets:
        sim.ctrl[:] = q
        sim.batch.step(nstep=nstep)
    return (time.perf_counter() - t0) / len(actions)


def run(sizes: Sizes, seed: int = 0, threads: int = 0, progress: Callable[[str], None] = print) -> list[Result]:
    results = []
    for n in sizes.num_envs:
        progress(f"[bench env] {sizes.task} on {sizes.robot} at {n} envs ...")
        task = bench_task(sizes.task, n, seed, threads, sizes.robot)
        rng = np.random.default_rng(seed)
        actions = rng.uniform(-0.3, 0.3, (sizes.steps, n, task.nj))
        task.step(actions[0])
        t0 = time.perf_counter()
        for a in actions:
            task.step(a)
        t_env = (time.perf_counter() - t0) / sizes.steps

        t_raw = raw_physics_seconds(task, actions, threads)
        fraction = t_raw / t_env
        results.append(
            Result(
                case=f"{sizes.task}, {sizes.robot}, {n} envs, random actions ({task.sim.batch.nthread} threads)",
                time_s=t_env,
                baselines_s={"raw physics (mujoco.batch, 4 sub-steps)": t_raw},
                goal=">= 70 % of the raw physics ceiling",
                metrics={"env_steps_per_s": n / t_env, "raw_steps_per_s": n / t_raw, "fraction_of_ceiling": fraction},
                met=fraction >= 0.7,
                subject="env step",
            )
        )
    return results
