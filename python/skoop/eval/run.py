"""A trained run, loaded for evaluation, and batched evaluation episodes.

Evaluation builds its own task from the run's environment configuration in
evaluation mode (no pushes, no observation noise, no curricula, full penalty
weights), with any overrides, and drives it with the deterministic (mean)
action of the actor. Every env runs the same number of episodes, so short
(failed) episodes are not over-represented.
"""

from __future__ import annotations

import copy
import dataclasses
import json
import math
import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from tensordict import TensorDict

from skoop.envs import LeggedConfig, LeggedTask, make_task
from skoop.koopman import KoopmanModel, KoopmanTrainer, RunningNormalizer
from skoop.rl.config import TrainConfig, apply_overrides
from skoop.rl.export import load_actor


@dataclass
class LoadedRun:
    run_dir: Path
    cfg: TrainConfig
    actor: torch.nn.Module
    koopman: KoopmanModel | None  # the run's Koopman model, if its variant has one
    normalizer: RunningNormalizer | None
    checkpoint: str
    iteration: int
    timestep: float  # the training simulation's physics step (s)

    @property
    def label(self) -> str:
        return f"{self.cfg.task}/{self.cfg.algo}/seed {self.cfg.seed} ({self.checkpoint})"

    @property
    def policy_dt(self) -> float:
        """The control period of training (s)."""
        return self.timestep * self.cfg.env.control.decimation

    def identity(self) -> dict:
        """Which run and checkpoint a result is about: the head of every result file."""
        return {
            "run": str(self.run_dir),
            "task": self.cfg.task,
            "algo": self.cfg.algo,
            "seed": self.cfg.seed,
            "checkpoint": self.checkpoint,
            "iteration": self.iteration + 1,
        }

    def policy(self, obs: dict[str, np.ndarray]) -> np.ndarray:
        """The mean action for a batch of observation groups."""
        n = obs["policy"].shape[0]
        with torch.inference_mode():
            td = TensorDict({"policy": torch.from_numpy(obs["policy"])}, batch_size=[n])
            return self.actor(td).double().numpy()


def load_run(run_dir: Path | str, checkpoint: Path | None = None) -> LoadedRun:
    """The actor (and Koopman model) of a run's latest checkpoint (or `checkpoint`)."""
    run_dir = Path(run_dir)
    actor, task, info = load_actor(run_dir, checkpoint)
    cfg: TrainConfig = info["cfg"]
    torch.set_num_threads(max(1, cfg.torch_threads))
    model = normalizer = None
    spec = info["rsl_rl_config"]["algorithm"].get("koopman")
    if spec is not None:
        saved = info["state"]["alg"].get("koopman")
        if saved is None:
            raise ValueError(f"checkpoint {info['checkpoint']} of a {cfg.algo} run holds no Koopman model")
        kcfg = dataclasses.replace(spec["config"], replay_capacity=2 * (spec["config"].horizon + 1))
        trainer = KoopmanTrainer(kcfg, 1, task.frame_layout.dim, task.nj, spec["state_rep"], spec["action_rep"])
        trainer.model.load_state_dict(saved["model"])
        trainer.normalizer.load_state_dict(saved["normalizer"])
        model, normalizer = trainer.model.eval(), trainer.normalizer
    return LoadedRun(
        run_dir,
        cfg,
        actor,
        model,
        normalizer,
        info["checkpoint"],
        int(info["iteration"]),
        float(task.model.opt.timestep),
    )


def eval_env_config(
    cfg: TrainConfig, num_envs: int, seed: int, mirrored: bool = False, ood: bool = False, overrides: Sequence[str] = ()
) -> LeggedConfig:
    """The run's environment in evaluation mode; `mirrored` gives the mirrored
    task (left door, mirrored commands); `overrides` are env.* key=value settings."""
    if num_envs < 1:
        raise ValueError(f"num_envs must be at least 1, got {num_envs}")
    train = copy.deepcopy(cfg)
    apply_overrides(train, list(overrides))
    env = train.env
    env.num_envs, env.seed, env.eval_mode = num_envs, seed, True
    if ood:
        env.ood_orientation_deg = 15.0  # TASKS.md: roll, pitch and yaw each + U(+-15 deg)
    return env.mirrored() if mirrored else env


def sides_to_run(env_cfg: LeggedConfig, side: str) -> tuple[str, ...]:
    """ "both" means right and left, unless the mirrored task is the task itself
    (every draw symmetric, as walk-slope's): then the left side would only
    repeat the right one."""
    if side not in ("right", "left", "both"):
        raise ValueError(f"side must be right, left or both, got {side!r}")
    if side != "both":
        return (side,)
    return ("right", "left") if env_cfg.mirrored() != env_cfg else ("right",)


#: called before every step with the task in the state the actions are taken in
#: (task.episode_step == 0 marks an episode's first state; states after an
#: episode's last step are never seen: the task resets inside its step)
StepHook = Callable[[LeggedTask, np.ndarray], None]


def run_episodes(
    run: LoadedRun,
    env_cfg: LeggedConfig,
    episodes_per_env: int,
    on_step: StepHook | None = None,
    progress: Callable[[str], None] | None = None,
) -> tuple[LeggedTask, dict[str, np.ndarray]]:
    """Run `episodes_per_env` episodes in every env; returns the task and the
    outcomes of all counted episodes (one array per outcome name, plus "env")."""
    if episodes_per_env < 1:
        raise ValueError(f"episodes_per_env must be at least 1, got {episodes_per_env}")
    task = make_task(run.cfg.task, env_cfg, run.cfg.robot)
    remaining = np.full(task.num_envs, episodes_per_env)
    outcomes: dict[str, list[np.ndarray]] = {}
    obs, steps = task.last_obs, 0
    total = episodes_per_env * task.num_envs
    while remaining.any():
        actions = run.policy(obs)
        if on_step is not None:
            on_step(task, actions)
        obs, *_ = task.step(actions)
        steps += 1
        fin = task.finished
        counted = remaining[fin["ids"]] > 0
        if counted.any():
            ids = fin["ids"][counted]
            remaining[ids] -= 1
            outcomes.setdefault("env", []).append(ids.astype(np.float64))
            for name, values in fin.items():
                if name != "ids":
                    outcomes.setdefault(name, []).append(np.asarray(values, dtype=np.float64)[counted])
            if progress is not None:
                progress(f"  {total - int(remaining.sum())}/{total} episodes ({steps} steps)")
    return task, {k: np.concatenate(v) for k, v in outcomes.items()}


def jsonable(x):
    """`x` with numpy values as Python ones, NaN as None and infinities as
    "inf"/"-inf" (which float() reads back): valid JSON."""
    if isinstance(x, dict):
        return {str(k): jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return jsonable(x.tolist())
    if isinstance(x, (bool, np.bool_)):
        return bool(x)
    if isinstance(x, (np.floating, float)):
        x = float(x)
        return x if math.isfinite(x) else None if math.isnan(x) else ("inf" if x > 0 else "-inf")
    if isinstance(x, np.integer):
        return int(x)
    return x


def save_json(obj: dict, path: Path) -> Path:
    """Write `obj` as JSON atomically (see :func:`jsonable`)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(json.dumps(jsonable(obj), indent=2, allow_nan=False))
    os.replace(tmp, path)
    return path
