"""A seeded short rollout of each task, recorded to a fixture so that a
refactor of the env code can show that behaviour did not change (issue 17).

    python -m tests.envs.behaviour          # rewrite tests/envs/fixtures/behaviour_<task>.npz

Rewrite the fixtures only for a change meant to alter behaviour (or a new
MuJoCo release that steps differently); say which in the commit.
"""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np

from skoop.envs import TASKS, make_task, task_config

FIXTURES = Path(__file__).parent / "fixtures"
NUM_ENVS, STEPS, SEED = 4, 100, 3


def fixture_path(task: str) -> Path:
    return FIXTURES / f"behaviour_{task}.npz"


def rollout(task_name: str) -> dict[str, np.ndarray]:
    """Observations, weighted reward terms, rewards, dones and each termination
    term of every step, under seeded random actions (training mode: noise,
    randomisation and curricula on)."""
    cfg = task_config(task_name)
    cfg.num_envs, cfg.seed, cfg.sim_threads = NUM_ENVS, SEED, 1
    task = make_task(task_name, cfg)
    # per env a wider spread, up to joint limits and jumps, so every termination term fires
    spread = np.array([1.0, 2.0, 4.0, 8.0])[:, None]
    actions = np.random.default_rng(SEED).uniform(-1.0, 1.0, (STEPS, NUM_ENVS, task.nj)) * spread
    steps: dict[str, list[np.ndarray]] = {}

    def keep(key: str, value) -> None:
        steps.setdefault(key, []).append(np.array(value, dtype=np.float64, copy=True))

    for k, v in task.last_obs.items():
        keep(f"initial_obs/{k}", v)
    for a in actions:
        obs, rewards, dones, time_outs, _ = task.step(a)
        for k, v in obs.items():
            keep(f"obs/{k}", v)
        keep("reward", rewards)
        keep("done", dones)
        keep("time_out", time_outs)
        for k, v in task.reward_terms_last.items():
            keep(f"reward_term/{k}", v)
        for k, v in task.termination_last.items():
            keep(f"termination/{k}", v)
    return {k: np.stack(v) for k, v in steps.items()}


def write_all() -> None:
    FIXTURES.mkdir(exist_ok=True)
    for name in TASKS:
        record = rollout(name)
        np.savez_compressed(fixture_path(name), mujoco_version=np.array(mujoco.__version__), **record)
        print(f"{fixture_path(name)}: {len(record)} arrays, {int(record['done'].sum())} episodes ended")


if __name__ == "__main__":
    write_all()
