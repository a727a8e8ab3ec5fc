"""SKooP on rsl-rl-lib: a PPO subclass that owns the Koopman trainer (the way
PPO owns RND), and the critic model that reads the Koopman latent.

Data flow per env step: the action u_k for the predicted latent (the sampled
one, or the policy's mean with ``koopman.predict_action=mean``) is written
into the observation TensorDict ("koopman_action"), so it is stored with the
observations; the critic computes its latent from x_k ("koopman") and u_k
with the current autoencoder at rollout time. (x_k, the sampled u_k, episode
start) go into the Koopman replay.

The autoencoder and its normaliser's statistics stay fixed through a rollout
(its states join the statistics when its update begins, and only the Koopman
minibatches change the autoencoder). So the latent stored with each transition
is the one its value was computed with, from the rollout's statistics and
model, and PPO's minibatches read it from the storage. The Koopman trainer then takes
its K minibatches, from its own replay with its own optimiser. Neither
update reads what the other writes, so by default the Koopman minibatches run
on a second thread while PPO updates; ``koopman.background_update=false``
runs them after it, with the same result.
"""

from __future__ import annotations

import math
from concurrent.futures import ThreadPoolExecutor, wait
from typing import Any

import torch
from rsl_rl.algorithms import PPO
from rsl_rl.models import MLPModel
from tensordict import TensorDict

from skoop import _native
from skoop.distributed import broadcast_state
from skoop.koopman import KoopmanConfig, KoopmanTrainer
from skoop.nn import use_fast_elu
from skoop.symmetry import Rep

LATENT, ACTION, STATE = "koopman_latent", "koopman_action", "koopman"


def _join(job) -> None:
    """Wait for `job`, through repeated Ctrl-C too; a Ctrl-C during the wait is
    raised once the job is done."""
    interrupted = False
    while True:
        try:
            wait([job])
            break
        except KeyboardInterrupt:
            interrupted = True
    if interrupted:
        raise KeyboardInterrupt


class FastEluMLPModel(MLPModel):
    """rsl-rl-lib's MLPModel with skoop's ELU in place of its nn.ELU, which is slow on the
    CPU (skoop.nn.activations): the model class of every actor and critic that
    rsl_rl_config names, so training and evaluation build the same networks."""

    def __init__(self, *args: Any, **kwargs: Any):
        super().__init__(*args, **kwargs)
        use_fast_elu(self)


class KoopmanCritic(FastEluMLPModel):
    """FastEluMLPModel whose input group "koopman_latent" is filled by
    the current Koopman model: z_{k+1} = A f(x_k) + B u_k when ``predict``,
    else z_k = f(x_k); detached. It is computed on every forward, except while
    ``stored_latent_is_current``: SkoopPPO sets that during PPO's epochs, which
    read the latent stored at rollout (the Koopman trainer may be changing
    the model meanwhile, on its own thread)."""

    koopman: KoopmanTrainer | None = None  # set by SkoopPPO once both exist
    predict: bool = True
    stored_latent_is_current: bool = False

    def forward(self, obs: TensorDict, masks=None, hidden_state=None, stochastic_output: bool = False):
        if self.koopman is None:
            raise RuntimeError("KoopmanCritic used before SkoopPPO attached its Koopman trainer")
        if not self.stored_latent_is_current:
            obs[LATENT] = self.latent(obs)
        return super().forward(obs, masks=masks, hidden_state=hidden_state, stochastic_output=stochastic_output)

    def latent(self, obs: TensorDict) -> torch.Tensor:
        assert self.koopman is not None  # forward() checked
        return self.koopman.latent(obs[STATE], obs[ACTION] if self.predict else None)


class SkoopPPO(PPO):
    """PPO plus an online Koopman autoencoder whose latent feeds the critic."""

    koopman: KoopmanTrainer | None
    _episode_starts: torch.Tensor  # per env: does its next transition start an episode (for the replay)
    mid_update: bool = False  # inside update(): an interrupt now leaves part of its minibatches applied
    # the normaliser's staged states as the update began (the rollout's), for
    # the checkpoint of an interrupted update, which holds the statistics of
    # the last finished iteration; None without a Koopman model
    staged_at_update: dict | None = None

    @classmethod
    def construct_algorithm(cls, obs: TensorDict, env: Any, cfg: dict, device: str) -> SkoopPPO:
        """As PPO's, plus the Koopman trainer. `cfg["algorithm"]["koopman"]` holds
        {"config": KoopmanConfig, "predict": bool, "state_rep", "action_rep",
        "critic_base_rep"}; the reps are None for the non-symmetric variants, and
        a symmetric critic's input representation is critic_base_rep + the latent's."""
        alg_cfg = dict(cfg["algorithm"])
        kspec = alg_cfg.pop("koopman", None)
        cfg = {**cfg, "algorithm": alg_cfg}
        trainer = None
        if kspec is not None:
            kcfg: KoopmanConfig = kspec["config"]
            trainer = KoopmanTrainer(
                kcfg,
                env.num_envs,
                obs[STATE].shape[1],
                env.num_actions,
                kspec.get("state_rep"),
                kspec.get("action_rep"),
                device=device,
            )
            # the models and the rollout storage size themselves from these placeholders
            obs = obs.clone()
            obs[LATENT] = torch.zeros(env.num_envs, trainer.latent_dim, device=obs.device)
            obs[ACTION] = torch.zeros(env.num_envs, env.num_actions, device=obs.device)
            base_rep, latent_rep = kspec.get("critic_base_rep"), trainer.latent_rep
            if base_rep is not None:
                if latent_rep is None:
                    raise TypeError("a symmetric critic needs an equivariant Koopman model (koopman.kind=ecdae)")
                network = dict(cfg["critic"]["network_cfg"])
                network["in_rep"] = Rep.direct_sum([base_rep, latent_rep], "critic input")
                cfg["critic"] = {**cfg["critic"], "network_cfg": network}
        alg = super().construct_algorithm(obs, env, cfg, device)
        alg.koopman = trainer
        alg.iteration = 0
        alg._episode_starts = torch.ones(env.num_envs, dtype=torch.bool)
        if trainer is not None:
            if not isinstance(alg.critic, KoopmanCritic):
                raise TypeError("a Koopman variant needs the critic class skoop.rl.ppo:KoopmanCritic")
            alg.critic.koopman = trainer
            alg.critic.predict = bool(kspec["predict"])
        return alg

    # --- rollout

    def act(self, obs: TensorDict) -> torch.Tensor:
        if self.koopman is None:
            return super().act(obs)
        # PPO.act's steps, with the sampled action written into the observations
        # before the critic reads them (tests/rl/test_ppo.py pins PPO.act)
        self.transition.hidden_states = (self.actor.get_hidden_state(), self.critic.get_hidden_state())
        actions = self.actor(obs, stochastic_output=True).detach()
        # the predicted latent's input, stored with the observations
        obs[ACTION] = self.actor.output_mean.detach() if self._predict_from_mean else actions
        self.transition.actions = actions
        self.transition.values = self.critic(obs).detach()
        self.transition.actions_log_prob = self.actor.get_output_log_prob(actions).detach()
        self.transition.distribution_params = tuple(p.detach() for p in self.actor.output_distribution_params)
        self.transition.observations = obs
        return actions

    def process_env_step(self, obs: TensorDict, rewards: torch.Tensor, dones: torch.Tensor, extras: dict) -> dict:
        if self.koopman is not None:
            k_obs = self.transition.observations
            self.koopman.add(k_obs[STATE], self.transition.actions, self._episode_starts)
            self._episode_starts = dones.detach().to("cpu", torch.bool).clone()
        return super().process_env_step(obs, rewards, dones, extras)

    def compute_returns(self, obs: TensorDict) -> None:
        if self.koopman is not None:
            # the last state's value needs an action for the predicted latent,
            # drawn as for every stored value (METHOD.md 4)
            obs[ACTION] = self.actor(obs, stochastic_output=not self._predict_from_mean).detach()
        super().compute_returns(obs)

    @property
    def _predict_from_mean(self) -> bool:
        return self.koopman is not None and self.koopman.cfg.predict_action == "mean"

    # --- learning

    def update(self) -> tuple[dict[str, float], dict[str, float]]:
        if self.koopman is not None:
            self.staged_at_update = self.koopman.normalizer.get_extra_state()
        self.mid_update = True
        try:
            if self.koopman is None:
                loss_dict, stats_dict = super().update()
                koopman_losses: dict[str, float] = {}
            else:
                loss_dict, stats_dict, koopman_losses = self._update_with_koopman()
        except (RuntimeError, ValueError) as e:
            # a parameter that went NaN in one minibatch breaks the next one's
            # sampling (torch.distributions' checks) before the end-of-update check
            bad = self._non_finite_parameters()
            if bad:
                raise FloatingPointError(
                    f"training diverged at iteration {self.iteration}: non-finite {', '.join(bad[:5])} ({e})"
                ) from e
            raise
        loss_dict.update(
            {k.replace("koopman/", "koopman_"): v for k, v in koopman_losses.items() if k != "koopman/beta"}
        )
        if self.koopman is not None:
            a, _ = self.koopman.model.matrices()
            stats_dict["Koopman/spectral_radius"] = _native.spectral_radius(a)
            stats_dict["Koopman/replay_windows"] = float(len(self.koopman.replay))
            if koopman_losses:
                stats_dict["Koopman/beta"] = koopman_losses["koopman/beta"]
        bad = [
            k for k, v in {**loss_dict, **stats_dict}.items() if not math.isfinite(v)
        ] + self._non_finite_parameters()
        if bad:
            raise FloatingPointError(
                f"training diverged at iteration {self.iteration}: non-finite {', '.join(bad[:5])}"
            )
        self.iteration += 1
        self.mid_update = False
        return loss_dict, stats_dict

    def _update_with_koopman(self) -> tuple[dict[str, float], dict[str, float], dict[str, float]]:
        # PPO reads the latents stored at rollout; the rollout's states join
        # the statistics now, for the Koopman minibatches and the next rollout
        koopman = self.koopman
        assert koopman is not None  # update() calls this with a Koopman model only
        koopman.commit_statistics()
        ready = koopman.ready_everywhere()
        job = None
        try:
            if ready and koopman.cfg.background_update:
                job = self._koopman_worker().submit(koopman.update, self.iteration)
            self.critic.stored_latent_is_current = True
            loss_dict, stats_dict = super().update()
        finally:
            self.critic.stored_latent_is_current = False
            if job is not None:
                _join(job)  # even on Ctrl-C: a checkpoint must not catch the Koopman model mid-step
        if job is not None:
            koopman_losses = job.result()  # re-raises what the Koopman update raised
        elif ready:
            koopman_losses = koopman.update(self.iteration)
        else:
            koopman_losses = {}
        return loss_dict, stats_dict, koopman_losses

    def broadcast_parameters(self) -> None:
        """Rank 0's actor, critic and (here) Koopman model and normaliser on every rank."""
        super().broadcast_parameters()
        if self.koopman is not None:
            broadcast_state(self.koopman.model)
            broadcast_state(self.koopman.normalizer)

    def _koopman_worker(self) -> ThreadPoolExecutor:
        if getattr(self, "_worker", None) is None:
            self._worker = ThreadPoolExecutor(max_workers=1, thread_name_prefix="koopman-update")
        return self._worker

    def _non_finite_parameters(self) -> list[str]:
        named = list(self._named_parameters())
        if torch.stack([torch.isfinite(p).all() for _, p in named]).all():  # one device sync
            return []
        return [name for name, p in named if not torch.isfinite(p).all()]

    def _named_parameters(self):
        yield from (("actor." + n, p) for n, p in self.actor.named_parameters())
        yield from (("critic." + n, p) for n, p in self.critic.named_parameters())
        if self.koopman is not None:
            yield from (("koopman." + n, p) for n, p in self.koopman.model.named_parameters())

    def train_mode(self) -> None:
        super().train_mode()
        if self.koopman is not None:
            self.koopman.model.train()

    def eval_mode(self) -> None:
        super().eval_mode()
        if self.koopman is not None:
            self.koopman.model.eval()

    # --- checkpoints

    def save(self, include_replay: bool | None = None) -> dict:
        saved = super().save()
        saved["skoop_iteration"] = self.iteration
        if self.koopman is not None:
            saved["koopman"] = self.koopman.state_dict(include_replay)
        return saved

    def load(self, loaded_dict: dict, load_cfg: dict | None = None, strict: bool = True) -> bool:
        result = super().load(loaded_dict, load_cfg, strict)
        self.iteration = int(loaded_dict.get("skoop_iteration", 0))
        # the envs restart their episodes on resume: the replay must not join
        # their first states to the saved trajectories
        self._episode_starts = torch.ones_like(self._episode_starts)
        if self.koopman is not None:
            if "koopman" not in loaded_dict:
                raise ValueError("this checkpoint has no Koopman trainer state, but the run uses one")
            self.koopman.load_state_dict(loaded_dict["koopman"])
        return result
