"""rsl-rl-lib's VecEnv interface over a task: torch TensorDicts on the policy's
device, physics and task logic on CPU threads in numpy."""

from __future__ import annotations

import numpy as np
import torch
from tensordict import TensorDict

from skoop.envs.legged import LeggedTask


class SimulationDiverged(FloatingPointError):
    """The simulation returned NaN or infinite observations or rewards (the
    physics blew up, usually under a diverged policy's actions); training
    treats it as a divergence, as a non-finite update."""


class RslRlVecEnv:
    def __init__(self, task: LeggedTask, device: str | torch.device = "cpu"):
        self.task = task
        self.device = torch.device(device)
        self.num_envs = task.num_envs
        self.num_actions = task.nj
        self.max_episode_length = task.max_episode_length
        self.cfg = task.cfg

    @property
    def episode_length_buf(self) -> torch.Tensor:
        return torch.from_numpy(self.task.episode_step).to(self.device)

    @episode_length_buf.setter
    def episode_length_buf(self, value: torch.Tensor) -> None:
        # rsl-rl-lib assigns random lengths here to spread the first resets
        self.task.episode_step[:] = value.detach().cpu().numpy().astype(np.int64)

    def _obs(self, obs: dict[str, np.ndarray]) -> TensorDict:
        return TensorDict(
            {k: torch.from_numpy(v).to(self.device) for k, v in obs.items()},
            batch_size=[self.num_envs],
            device=self.device,
        )

    def get_observations(self) -> TensorDict:
        return self._obs(self.task.last_obs)

    def step(self, actions: torch.Tensor) -> tuple[TensorDict, torch.Tensor, torch.Tensor, dict]:
        if actions.shape != (self.num_envs, self.num_actions):
            raise ValueError(
                f"actions must have shape ({self.num_envs}, {self.num_actions}), got {tuple(actions.shape)}"
            )
        obs, rewards, dones, time_outs, log = self.task.step(actions.detach().to("cpu", torch.float64).numpy())
        _refuse_non_finite({**obs, "rewards": rewards})
        # per-episode arrays (termination flags) as tensors: rsl-rl-lib's logger averages them over the iteration
        log = {k: torch.from_numpy(v) if isinstance(v, np.ndarray) else v for k, v in log.items()}
        extras = {"time_outs": torch.from_numpy(time_outs).to(self.device), "log": log}
        return (
            self._obs(obs),
            torch.from_numpy(rewards.astype(np.float32)).to(self.device),
            torch.from_numpy(dones).to(self.device),
            extras,
        )


def _refuse_non_finite(outputs: dict[str, np.ndarray]) -> None:
    for name, value in outputs.items():
        if not np.isfinite(value).all():
            envs = np.flatnonzero(~np.isfinite(value.reshape(len(value), -1)).all(axis=1))
            raise SimulationDiverged(f"the simulation returned non-finite {name} in env(s) {envs[:5].tolist()}")
