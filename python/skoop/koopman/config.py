"""Configuration of the Koopman autoencoder and its online training (METHOD.md 2-3)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal


@dataclass
class LossConfig:
    """Loss = w_sr L_sr + w_lp L_lp + w_sp L_sp, each averaged over the window.

    ``norm="squared"`` uses ||.||^2 as in the paper (Eq. 7); ``norm="l2"`` the
    un-squared norm of the reference code (see :meth:`reference_code`)."""

    norm: Literal["squared", "l2"] = "squared"
    w_sr: float = 1.0  # state reconstruction
    w_lp: float = 1.0  # latent prediction
    w_sp: float = 1.0  # state prediction

    @classmethod
    def reference_code(cls) -> LossConfig:
        """The reference implementation's choice: un-squared norms, w_lp = 0.1 sqrt(3)."""
        return cls(norm="l2", w_lp=0.1 * math.sqrt(3.0))


@dataclass
class KoopmanConfig:
    # model
    kind: Literal["cdae", "ecdae"] = "cdae"  # plain, or equivariant with isotypic latent
    latent_multiplier: int = 3  # n = multiplier x state dim
    constant_observable: bool = True  # one latent coordinate fixed at 1 (counted in n)
    hidden_dims: tuple[int, ...] = (128, 128, 128, 128)
    activation: str = "elu"
    horizon: int = 5
    normalize: bool = True  # running mean/std of the state, updated once per rollout
    loss: LossConfig = field(default_factory=LossConfig)
    # online training
    learning_rate: float = 1e-3
    minibatches_per_iteration: int = 8
    batch_size: int = 256
    # replay: capacity counts env-steps over all envs and must leave every env
    # horizon+1 steps (the paper's 10 000 cannot at 8192 envs; its code used 100 000)
    replay_capacity: int = 100_000
    alpha: float = 0.6
    eps: float = 1e-6
    beta_start: float = 0.4
    beta_end: float = 1.0
    # None: over the run's iterations (METHOD.md: "over training"); the reference code used 20 000
    beta_anneal_iterations: int | None = None
    save_replay: bool = True  # put the replay buffer into checkpoints
    # run the K minibatches on a second thread while PPO updates (the two
    # touch disjoint state; the result is the same as running them in turn)
    background_update: bool = True
    seed: int = 0
    # the action u_k in the critic's predicted latent z_{k+1} = A f(x_k) + B u_k:
    # "sampled", the action taken (METHOD.md 4, the paper's), makes the value of a
    # state depend on the action drawn in it, so PPO's baseline is action-dependent;
    # "mean", the policy's mean action at x_k, keeps it a function of the state
    predict_action: Literal["sampled", "mean"] = "sampled"

    def __post_init__(self) -> None:
        if self.kind not in ("cdae", "ecdae"):
            raise ValueError(f"koopman kind must be 'cdae' or 'ecdae', got {self.kind!r}")
        if self.predict_action not in ("sampled", "mean"):
            raise ValueError(f"koopman predict_action must be 'sampled' or 'mean', got {self.predict_action!r}")
        if self.loss.norm not in ("squared", "l2"):
            raise ValueError(f"loss norm must be 'squared' or 'l2', got {self.loss.norm!r}")
        for name in (
            "latent_multiplier",
            "horizon",
            "minibatches_per_iteration",
            "batch_size",
            "beta_anneal_iterations",
        ):
            if getattr(self, name) is not None and getattr(self, name) < 1:
                raise ValueError(f"koopman {name} must be at least 1, got {getattr(self, name)}")
        if not self.learning_rate > 0:
            raise ValueError(f"koopman learning_rate must be > 0, got {self.learning_rate}")
