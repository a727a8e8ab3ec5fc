"""Online training of the Koopman autoencoder beside PPO (METHOD.md section 3).

The trainer owns the model, its Adam optimiser, the prioritised
:class:`~skoop._native.SequenceReplay` of trajectory windows and the state
normaliser. Every env step goes in through :meth:`add`; each PPO iteration
calls :meth:`update` for K prioritised minibatches, and the critic's latent
comes from :meth:`latent`. The states added join the normaliser's statistics
at :meth:`commit_statistics` (at the latest when :meth:`update` begins), so a
rollout's latents all use the statistics it began with.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch

from skoop import _native
from skoop.distributed import all_ranks, average_gradients
from skoop.koopman.config import KoopmanConfig
from skoop.koopman.losses import window_losses
from skoop.koopman.model import KoopmanModel, build_model
from skoop.koopman.normalizer import RunningNormalizer
from skoop.symmetry import Rep

STATE_FORMAT = 1


def _numpy(x: Any, dtype) -> np.ndarray:
    if isinstance(x, torch.Tensor):
        x = x.detach().cpu().numpy()
    return np.ascontiguousarray(x, dtype=dtype)


class KoopmanTrainer:
    def __init__(
        self,
        cfg: KoopmanConfig,
        num_envs: int,
        state_dim: int,
        action_dim: int,
        state_rep: Rep | None = None,
        action_rep: Rep | None = None,
        device: str | torch.device = "cpu",
        dtype: torch.dtype = torch.float32,
    ):
        if cfg.beta_anneal_iterations is None:
            raise ValueError(
                "koopman beta_anneal_iterations is unset: a training run sets it to its iterations; "
                "give it for a trainer of your own"
            )
        self.cfg = cfg
        self.beta_anneal_iterations: int = cfg.beta_anneal_iterations
        self.device = torch.device(device)
        if self.device.type == "cuda" and self.device.index is None:
            # explicit: "cuda" means the calling thread's current device, and the
            # update may run on another thread
            self.device = torch.device("cuda", torch.cuda.current_device())
        self.dtype = dtype
        self.num_envs, self.state_dim, self.action_dim = num_envs, state_dim, action_dim
        self.model: KoopmanModel = build_model(cfg, state_dim, action_dim, state_rep, action_rep).to(self.device, dtype)
        self.optimizer = torch.optim.Adam(self.model.parameters(), lr=cfg.learning_rate)
        # the ecDAE needs statistics that respect the symmetry (see RunningNormalizer)
        symmetry = state_rep if cfg.kind == "ecdae" else None
        self.normalizer = RunningNormalizer(state_dim, symmetry).to(self.device)
        self.replay = _native.SequenceReplay(
            cfg.replay_capacity, num_envs, state_dim, action_dim, cfg.horizon, cfg.alpha, cfg.eps
        )
        self.rng = np.random.default_rng(cfg.seed)
        self.updates = 0  # minibatch steps taken
        self.group: object | None = None  # see distribute()

    def distribute(self, group: object) -> None:
        """Train as one of the ranks of `group` (skoop.distributed): every
        minibatch's gradients averaged over the ranks, the normaliser's staged
        states merged, readiness agreed. The replay stays this rank's own."""
        self.group = group
        self.normalizer.group = group

    @property
    def latent_dim(self) -> int:
        return self.model.latent_dim

    @property
    def latent_rep(self) -> Rep | None:
        return self.model.latent_rep

    @property
    def ready(self) -> bool:
        """Whether the replay holds enough windows for a minibatch (warm-up done)."""
        return len(self.replay) >= self.cfg.batch_size

    def ready_everywhere(self) -> bool:
        """:attr:`ready` on every rank (the minibatches are collective)."""
        if self.group is None:
            return self.ready
        return all_ranks(self.ready, self.group)

    @property
    def replay_full(self) -> bool:
        """Whether every env's part of the replay holds data (the warm-up's goal)."""
        return self.replay.steps_added >= self.replay.slots_per_env

    def add(self, states: Any, actions: Any, episode_starts: Any) -> None:
        """One env step of all envs: states (N, d), the actions taken in them
        (N, m), and which states begin an episode (N,)."""
        s = _numpy(states, np.float32)
        self.replay.add(s, _numpy(actions, np.float32), _numpy(episode_starts, bool))
        if self.cfg.normalize:
            self.normalizer.stage(s)

    def commit_statistics(self) -> None:
        """Let the normaliser's statistics include every state added so far."""
        self.normalizer.commit()

    def beta(self, iteration: int) -> float:
        """Importance-sampling exponent, linear from beta_start to beta_end."""
        frac = min(max(iteration, 0) / self.beta_anneal_iterations, 1.0)
        return self.cfg.beta_start + frac * (self.cfg.beta_end - self.cfg.beta_start)

    def _tensor(self, x: np.ndarray) -> torch.Tensor:
        return torch.as_tensor(x, device=self.device, dtype=self.dtype)

    def update(self, iteration: int) -> dict[str, float]:
        """K prioritised minibatches; returns mean losses for logging."""
        if not self.ready:
            raise RuntimeError(
                f"Koopman replay holds {len(self.replay)} windows, fewer than a minibatch of "
                f"{self.cfg.batch_size}: fill it with warm-up rollouts first"
            )
        self.commit_statistics()
        self.model.train()
        sums = {
            "koopman/loss": 0.0,
            "koopman/reconstruction": 0.0,
            "koopman/latent_prediction": 0.0,
            "koopman/state_prediction": 0.0,
        }
        beta = self.beta(iteration)
        for _ in range(self.cfg.minibatches_per_iteration):
            batch = self.replay.sample(self.cfg.batch_size, beta, int(self.rng.integers(2**63)))
            states = self.normalizer(self._tensor(batch["states"]))
            losses = window_losses(self.model, states, self._tensor(batch["actions"]), self.cfg.loss)
            loss = (self._tensor(batch["weights"]) * losses.total).mean()
            self.optimizer.zero_grad(set_to_none=True)
            loss.backward()
            if self.group is not None:
                loss = average_gradients(self.model.parameters(), loss, self.group)
            if not torch.isfinite(loss):
                raise FloatingPointError(f"Koopman loss became {loss.item()} at update {self.updates}")
            self.optimizer.step()
            self.replay.update_priorities(batch["ids"], losses.total.detach().double().cpu().numpy())
            self.updates += 1
            for key, value in [
                ("koopman/loss", loss),
                ("koopman/reconstruction", losses.reconstruction.mean()),
                ("koopman/latent_prediction", losses.latent_prediction.mean()),
                ("koopman/state_prediction", losses.state_prediction.mean()),
            ]:
                sums[key] += value.item()
        k = self.cfg.minibatches_per_iteration
        return {key: v / k for key, v in sums.items()} | {"koopman/beta": beta}

    @torch.no_grad()
    def latent(self, states: torch.Tensor, actions: torch.Tensor | None = None) -> torch.Tensor:
        """The critic's latent, detached: z_k = f(x_k), or z_{k+1} = A f(x_k) + B u_k
        when the actions taken are given. Computed on the states' device."""
        x = self.normalizer(states.to(self.device, self.dtype))
        u = None if actions is None else actions.to(self.device, self.dtype)
        return self.model.predict_latent(x, u).to(states.device, states.dtype)

    # --- checkpoints

    def state_dict(self, include_replay: bool | None = None) -> dict[str, Any]:
        """Everything to resume training; the replay when `include_replay`
        (default: the config's save_replay)."""
        include_replay = self.cfg.save_replay if include_replay is None else include_replay
        return {
            "format": STATE_FORMAT,
            "model": self.model.state_dict(),
            "optimizer": self.optimizer.state_dict(),
            "normalizer": self.normalizer.state_dict(),
            "replay": self.replay.state_dict() if include_replay else None,
            "rng": self.rng.bit_generator.state,
            "updates": self.updates,
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        if state.get("format") != STATE_FORMAT:
            raise ValueError(f"Koopman trainer state has format {state.get('format')!r}; expected {STATE_FORMAT}")
        self.model.load_state_dict(state["model"])
        self.optimizer.load_state_dict(state["optimizer"])
        self.normalizer.load_state_dict(state["normalizer"])
        if state["replay"] is not None:
            replay = _native.SequenceReplay.from_state_dict(state["replay"])
            if (replay.num_envs, replay.state_dim, replay.action_dim, replay.horizon) != (
                self.num_envs,
                self.state_dim,
                self.action_dim,
                self.cfg.horizon,
            ):
                raise ValueError("the saved Koopman replay does not match this trainer's envs, dimensions or horizon")
            self.replay = replay
        self.rng.bit_generator.state = state["rng"]
        self.updates = int(state["updates"])
