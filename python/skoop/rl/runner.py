"""The training runner: rsl-rl-lib's OnPolicyRunner plus what a long run needs
(Koopman warm-up, atomic checkpoints with the whole training state, a
one-line progress report, the last good state kept for a diverging run)."""

from __future__ import annotations

import contextlib
import copy
import dataclasses
import io
import os
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any, BinaryIO

import numpy as np
import torch
import torch.distributed as dist
from rsl_rl.runners import OnPolicyRunner
from rsl_rl.utils.logger import Logger

from skoop import distributed
from skoop.distributed import StopRequest, World
from skoop.envs import LeggedTask, RslRlVecEnv
from skoop.nn import EquivariantNetwork, std_orbits
from skoop.rl.config import TrainConfig
from skoop.rl.ppo import SkoopPPO
from skoop.symmetry import C2, Rep

CHECKPOINT_FORMAT = 1


def rsl_rl_config(cfg: TrainConfig, task: LeggedTask) -> dict:
    """The rsl-rl-lib train_cfg of a variant: class_name hooks, obs_groups, PPO settings."""
    v, p, m = cfg.variant, cfg.ppo, cfg.model
    reps: dict[str, Rep] = task.representations(C2) if v.symmetric else {}
    actor: dict[str, Any] = {
        "class_name": "skoop.rl.ppo:FastEluMLPModel",
        "hidden_dims": list(m.hidden_dims),
        "activation": m.activation,
    }
    critic: dict[str, Any] = {
        "class_name": "skoop.rl.ppo:KoopmanCritic" if v.koopman else "skoop.rl.ppo:FastEluMLPModel",
        "hidden_dims": list(m.hidden_dims),
        "activation": m.activation,
    }
    critic_groups = ["policy", "privileged"] + (["koopman_latent"] if v.koopman else [])
    if v.symmetric:
        actor["network_cfg"] = {
            "class_name": EquivariantNetwork,
            "in_rep": reps["policy"],
            "out_rep": reps["actions"],
            "hidden_dims": list(m.hidden_dims),
            "activation": m.activation,
        }
        actor["distribution_cfg"] = {
            "class_name": "skoop.nn.distributions:TiedGaussianDistribution",
            "orbits": std_orbits(reps["actions"]),
            "init_std": p.init_noise_std,
        }
        base = Rep.direct_sum([reps["policy"], reps["privileged"]], "critic input")
        critic["network_cfg"] = {
            "class_name": EquivariantNetwork,
            "in_rep": base,
            "out_rep": Rep.trivial(C2),
            "hidden_dims": list(m.hidden_dims),
            "activation": m.activation,
        }
    else:
        actor["distribution_cfg"] = {"class_name": "rsl_rl.modules:GaussianDistribution", "init_std": p.init_noise_std}
    algorithm: dict[str, Any] = {
        "class_name": SkoopPPO,
        "num_learning_epochs": p.num_learning_epochs,
        "num_mini_batches": p.num_mini_batches,
        "clip_param": p.clip_param,
        "gamma": p.gamma,
        "lam": p.lam,
        "value_loss_coef": p.value_loss_coef,
        "use_clipped_value_loss": p.use_clipped_value_loss,
        "entropy_coef": p.entropy_coef,
        "learning_rate": p.learning_rate,
        "max_grad_norm": p.max_grad_norm,
        "schedule": p.schedule,
        "desired_kl": p.desired_kl,
    }
    if v.koopman:
        algorithm["koopman"] = {
            # beta anneals over the whole run unless the config fixes its length
            "config": dataclasses.replace(
                cfg.koopman, beta_anneal_iterations=cfg.koopman.beta_anneal_iterations or cfg.iterations
            ),
            "predict": v.predict,
            "state_rep": task.frame_layout.rep(C2) if v.koopman == "ecdae" else None,
            "action_rep": task.robot.symmetry.rep(C2) if v.koopman == "ecdae" else None,
            "critic_base_rep": critic["network_cfg"]["in_rep"] if v.symmetric else None,
        }
    return {
        "num_steps_per_env": p.num_steps_per_env,
        "save_interval": cfg.save_interval,
        "obs_groups": {"actor": ["policy"], "critic": critic_groups},
        "actor": actor,
        "critic": critic,
        "algorithm": algorithm,
        "logger": "tensorboard",
        "check_for_nan": True,
    }


def atomic_write(path: Path, write: Callable[[BinaryIO], None]) -> None:
    """`write` into a temporary file in the same directory, then rename: a
    crash leaves either the old file or the new one, never half of one."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            umask = os.umask(0)
            os.umask(umask)
            os.fchmod(f.fileno(), 0o666 & ~umask)  # mkstemp makes it private; the file gets what any other would
            write(f)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


def remove_stale_temporaries(run_dir: Path) -> list[str]:
    """Delete what atomic_write left behind when a process died mid-write
    (`.model_6.pt.<random>.tmp`): called as a run starts or resumes, when no
    write of this run can be in flight. Returns the names removed."""
    stale = sorted(p for p in run_dir.glob(".*.tmp") if p.is_file())
    for p in stale:
        p.unlink(missing_ok=True)
    return [p.name for p in stale]


def atomic_save(obj: Any, path: Path) -> None:
    """torch.save, atomically (see atomic_write)."""
    atomic_write(path, lambda f: torch.save(obj, f))


def read_checkpoint(path: Path, map_location: str | torch.device) -> dict:
    """A skoop checkpoint's contents, or a clear error for a missing, corrupt or foreign file."""
    if not path.is_file():
        raise FileNotFoundError(f"no checkpoint at {path}")
    try:
        state = torch.load(path, weights_only=False, map_location=map_location)
    except Exception as e:  # truncated or foreign files raise many kinds of errors
        raise ValueError(f"checkpoint {path} is corrupt or not a skoop checkpoint ({type(e).__name__}: {e})") from None
    if not isinstance(state, dict) or state.get("format") != CHECKPOINT_FORMAT:
        raise ValueError(f"checkpoint {path} is not a skoop checkpoint of format {CHECKPOINT_FORMAT}")
    missing = [k for k in ("alg", "iter", "task", "rng") if k not in state]
    if missing or not isinstance(state["alg"], dict) or "actor_state_dict" not in state["alg"]:
        raise ValueError(f"checkpoint {path} is incomplete: it lacks {', '.join(missing) or 'the actor'}")
    return state


@contextlib.contextmanager
def checkpoint_fits(path: Path):
    """Loading a checkpoint into networks built from config.yaml: a mismatch (an
    edited algo or model.hidden_dims) is a ValueError saying so, not torch's
    size-mismatch traceback."""
    try:
        yield
    except (RuntimeError, KeyError) as e:
        detail = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
        raise ValueError(
            f"checkpoint {path} does not fit the networks its run's config.yaml describes "
            f"(were algo or model settings edited after training?): {detail}"
        ) from None


def refuse_non_finite(module: torch.nn.Module, path: Path) -> None:
    """A checkpoint whose weights hold NaN or inf gives no policy to run or export."""
    bad = [name for name, p in module.state_dict().items() if p.is_floating_point() and not torch.isfinite(p).all()]
    if bad:
        raise ValueError(
            f"checkpoint {path} holds non-finite weights ({', '.join(bad[:3])}{', ...' if len(bad) > 3 else ''}): "
            "it cannot be run, resumed or exported"
        )


def _clock(seconds: float) -> str:
    """h:mm:ss, with the hours past 24 (a paper-scale run takes days)."""
    minutes, secs = divmod(int(round(seconds)), 60)
    return f"{minutes // 60:d}:{minutes % 60:02d}:{secs:02d}"


class ProgressLogger(Logger):
    """rsl-rl-lib's Logger (the TensorBoard writer, episode statistics) with a
    report of one line per iteration for people instead of its printed block.
    It keeps each iteration's collection and learning seconds (for `skoop
    bench train`); with `keep_writer` a later learn() reuses the open writer."""

    def __init__(self, *args: Any, report: Callable[[dict], None], **kwargs: Any):
        super().__init__(*args, **kwargs)
        self.report = report
        self.phase_seconds: dict[str, list[float]] = {"collect": [], "learn": []}
        self.keep_writer = False

    def init_logging_writer(self) -> None:
        if self.keep_writer and self.writer is not None:
            return
        with contextlib.redirect_stdout(io.StringIO()):  # it reports storing git diffs of whatever repo holds it
            super().init_logging_writer()

    def log(self, **kw: Any) -> None:
        self.phase_seconds["collect"].append(kw["collect_time"])
        self.phase_seconds["learn"].append(kw["learn_time"])
        with contextlib.redirect_stdout(io.StringIO()):
            super().log(**kw)
        if self.writer is not None:  # rank 0 reports, as it logs
            self.report(kw)


class SkoopRunner(OnPolicyRunner):
    """With `world` of several ranks (skoop.distributed), each process runs one
    of these on its slice of the envs; rank 0 writes logs and checkpoints."""

    alg: SkoopPPO
    logger: ProgressLogger

    def __init__(
        self,
        env: RslRlVecEnv,
        train_cfg: dict,
        log_dir: str | None,
        device: str,
        total_iterations: int,
        world: World | None = None,
    ):
        self.world = world or World()
        super().__init__(env, train_cfg, log_dir, device)
        self.task = env.task
        self.total_iterations = total_iterations
        self.last_good: dict | None = None
        self.iteration_callbacks.append(SkoopRunner._remember_good_state)
        # a distributed run: stops agreed by all ranks, per-rank state gathered for checkpoints
        self.stop_request = StopRequest()
        self._rank_states: list[dict] | None = None
        self._last_iteration = -1
        self._time_before = 0.0
        if self.world.distributed:
            self.task.rank_sum = distributed.RankSum()
            if self.alg.koopman is not None:
                # its own group: its minibatches may run on a second thread beside PPO's collectives
                self.alg.koopman.distribute(distributed.new_group())
            self.iteration_callbacks.append(SkoopRunner._sync_ranks)
        # the logger OnPolicyRunner made, as its subclass (it holds no state yet)
        self.logger = ProgressLogger(
            log_dir=log_dir,
            cfg=self.cfg,
            env_cfg=self.env.cfg,
            num_envs=self.env.num_envs,
            is_distributed=self.is_distributed,
            gpu_world_size=self.gpu_world_size,
            gpu_global_rank=self.gpu_global_rank,
            device=self.device,
            report=self._report,
        )

    def _configure_multi_gpu(self) -> None:
        # rsl-rl-lib's own starts NCCL for CUDA devices only; skoop.distributed
        # has joined the ranks already (Gloo on the CPU), this tells PPO about them
        w = self.world
        self.gpu_world_size, self.gpu_global_rank, self.gpu_local_rank = w.size, w.rank, w.local_rank
        self.is_distributed = w.distributed
        self.cfg["multi_gpu"] = (
            {"global_rank": w.rank, "local_rank": w.local_rank, "world_size": w.size} if w.distributed else None
        )
        if w.distributed and not dist.is_initialized():
            raise RuntimeError("a runner of several ranks needs skoop.distributed.start() first")

    def say(self, message: str) -> None:
        """A progress line, from rank 0 only."""
        if self.world.main:
            print(message, flush=True)

    def learn(self, num_learning_iterations: int, init_at_random_ep_len: bool = False) -> None:
        start = 0 if self.current_learning_iteration is None else self.current_learning_iteration + 1
        self._last_iteration = start + num_learning_iterations - 1
        self._time_before = self.logger.tot_time  # of the run's earlier processes (a resume)
        if self.world.distributed:
            self._rank_states = distributed.gather_to_main(self._rank_state())
        super().learn(num_learning_iterations, init_at_random_ep_len)

    # --- the Koopman warm-up: fill the replay before the first policy update

    def warm_up(self) -> int:
        """Collect rollouts with the initial policy until the Koopman replay is
        full (METHOD.md 1; the reference's ceil(capacity / (envs x steps))
        rollouts); returns how many were needed (0 without Koopman)."""
        k = self.alg.koopman
        if k is None or (k.replay_full and k.ready):
            return 0
        steps = self.cfg["num_steps_per_env"]
        needed = -(-(k.replay.slots_per_env - k.replay.steps_added) // steps)
        self.say(
            f"[skoop] Koopman warm-up: filling the replay ({k.cfg.replay_capacity * self.world.size} env-steps) "
            f"with {needed} rollout(s) of the initial policy"
        )
        if self.world.distributed:
            self.alg.broadcast_parameters()  # every rank warms up with the same initial policy
        obs = self.env.get_observations().to(self.device)
        done, start, reported = 0, time.monotonic(), time.monotonic()
        with torch.inference_mode():
            while not k.replay_full:
                for _ in range(steps):
                    actions = self.alg.act(obs)
                    obs, rewards, dones, extras = self.env.step(actions.to(self.env.device))
                    self.alg.process_env_step(
                        obs.to(self.device), rewards.to(self.device), dones.to(self.device), extras
                    )
                self.alg.storage.clear()
                k.commit_statistics()  # as an update would: the next rollout normalises with this one's states in
                done += 1
                if self.world.distributed and distributed.any_rank(self.stop_request.requested):
                    raise KeyboardInterrupt
                if time.monotonic() - reported > 10:
                    reported = time.monotonic()
                    self.say(f"[skoop] Koopman warm-up: {done}/{needed} rollouts, {reported - start:.0f} s")
        if not k.ready_everywhere():
            raise RuntimeError(
                f"Koopman warm-up: the full replay holds {len(k.replay)} windows of {k.cfg.horizon + 1} steps "
                f"within an episode, fewer than a minibatch of {k.cfg.batch_size}: "
                "raise koopman.replay_capacity or lower koopman.batch_size"
            )
        self.say(
            f"[skoop] Koopman warm-up: {done} rollout(s) in {time.monotonic() - start:.1f} s, "
            f"{len(k.replay)} windows in the replay" + (" of rank 0" if self.world.distributed else "")
        )
        return done

    # --- progress

    def _report(self, kw: dict) -> None:
        lg, it = self.logger, kw["it"]
        done = it + 1 - kw["start_it"]
        per_it = (lg.tot_time - self._time_before) / max(done, 1)
        eta = per_it * (self.total_iterations - 1 - it)
        ret = lg.step_buffers.get("Training/mean_reward")
        ret_s = f"{np.mean(ret):8.3f}" if ret else "     n/a"
        length = f"{np.mean(lg.length_buffer):6.0f}" if len(lg.length_buffer) else "   n/a"
        koop = kw["loss_dict"].get("koopman_loss")
        koop_s = f" | koopman {koop:.4f}" if koop is not None else ""
        envs = self.env.num_envs * self.world.size
        steps = self.cfg["num_steps_per_env"] * envs / max(kw["collect_time"] + kw["learn_time"], 1e-9)
        print(
            f"[it {it + 1:>5}/{self.total_iterations}] return {ret_s} | ep len {length} | "
            f"value {kw['loss_dict']['value']:.4f}"
            f"{koop_s} | {steps:7.0f} steps/s | {per_it:5.2f} s/it | ETA {_clock(eta)}",
            flush=True,
        )

    @staticmethod
    def _remember_good_state(runner: SkoopRunner, it: int, loss_dict: dict, stats_dict: dict) -> None:
        # every iteration that got here was finite (SkoopPPO.update checks); keep
        # its learner state without the replay, for a checkpoint if a later one diverges
        runner.last_good = {"iter": it, "alg": copy.deepcopy(runner.alg.save(include_replay=False))}

    @staticmethod
    def _sync_ranks(runner: SkoopRunner, it: int, loss_dict: dict, stats_dict: dict) -> None:
        """Each iteration's end on every rank: a stop asked of any rank stops all
        of them here; before a checkpoint, rank 0 gathers what differs by rank."""
        stop = distributed.any_rank(runner.stop_request.requested)
        if stop or it % runner.cfg["save_interval"] == 0 or it == runner._last_iteration:
            runner._rank_states = distributed.gather_to_main(runner._rank_state())
        if stop:
            raise KeyboardInterrupt

    def _rng_state(self) -> dict:
        return {
            "torch": torch.get_rng_state(),
            "torch_cuda": self._cuda_rng_state(),
            "numpy_task": self.task.rng.bit_generator.state,
        }

    def _rank_state(self) -> dict:
        """What this rank alone holds: RNG states, its envs' part of the task's
        state, its Koopman replay and sampler."""
        k, task_state = self.alg.koopman, self.task.training_state()
        return {
            "rng": self._rng_state(),
            "env": {key: task_state[key] for key in self.task.per_env_state},
            "koopman": None
            if k is None
            else {"rng": k.rng.bit_generator.state, "replay": k.replay.state_dict() if k.cfg.save_replay else None},
        }

    # --- checkpoints

    def checkpoint(self, alg_state: dict | None = None, iteration: int | None = None) -> dict:
        state: dict[str, Any] = {
            "format": CHECKPOINT_FORMAT,
            "alg": self.alg.save() if alg_state is None else alg_state,
            "iter": self.current_learning_iteration if iteration is None else iteration,
            "task": self.task.training_state(),
            "rng": self._rng_state(),
            # the learning time and env steps so far, which the "/time" curves and the summary
            # count on from, so that a resumed run's curves continue rather than restart
            "elapsed": {"time": float(self.logger.tot_time), "steps": int(self.logger.tot_timesteps)},
        }
        if self.world.distributed:
            # the learner is the same on every rank; the rest as one process with all the envs would hold it
            state["world_size"] = self.world.size
            if state["alg"].get("koopman") is not None:
                state["alg"] = {**state["alg"], "koopman": {**state["alg"]["koopman"], "replay": None}}
            ranks = self._rank_states
            assert ranks is not None  # learn() gathers them before the first iteration
            for key in self.task.per_env_state:
                state["task"][key] = np.concatenate([r["env"][key] for r in ranks])
            state["ranks"] = [{"rng": r["rng"], "koopman": r["koopman"]} for r in ranks]
        return state

    def _uses_cuda(self) -> bool:
        return torch.device(self.device).type == "cuda"

    def _cuda_device(self) -> torch.device:
        d = torch.device(self.device)
        return d if d.index is not None else torch.device("cuda", torch.cuda.current_device())

    def _cuda_rng_state(self) -> torch.Tensor | None:
        """The generator of the run's own GPU (not every visible one: a resume may see fewer)."""
        return torch.cuda.get_rng_state(self._cuda_device()) if self._uses_cuda() else None

    #: whether rsl-rl-lib's learn() writes its checkpoints (`skoop bench train` times them apart)
    periodic_checkpoints: bool = True

    def save(self, path: str, infos: dict | None = None) -> None:
        if self.periodic_checkpoints:
            self.write_checkpoint(Path(path))

    def write_checkpoint(self, path: Path) -> None:
        """This iteration's checkpoint, then latest.pt naming it (rank 0 only)."""
        if self.world.main:
            self._save_as_latest(self.checkpoint(), path)

    @staticmethod
    def _save_as_latest(state: dict, path: Path) -> None:
        """A checkpoint, then latest.pt naming it."""
        atomic_save(state, path)
        atomic_save({"file": path.name, "iter": state["iter"]}, path.parent / "latest.pt")

    def load(
        self, path: str, load_cfg: dict | None = None, strict: bool = True, map_location: str | None = None
    ) -> dict:
        # onto the CPU: load_state_dict copies into the device's parameters and
        # moves optimiser state beside them, but leaves Adam's step counters on
        # the CPU (on the GPU they would cost a device wait per parameter per step)
        # in a distributed run rank 0 reads it (the others may not see the run directory)
        state = distributed.main_result(lambda: read_checkpoint(Path(path), map_location or "cpu"))
        alg_state, rng, own = self._rank_view(state)
        with checkpoint_fits(Path(path)):
            self.alg.load(alg_state, load_cfg, strict)
        refuse_non_finite(self.alg.actor, Path(path))
        self.current_learning_iteration = state["iter"]
        elapsed = state.get("elapsed")  # absent from checkpoints written before it was kept
        if elapsed is not None:
            self.logger.tot_time, self.logger.tot_timesteps = elapsed["time"], elapsed["steps"]
        self.last_good = {"iter": state["iter"], "alg": copy.deepcopy(self.alg.save(include_replay=False))}
        self.task.load_training_state(self._rank_task_state(state["task"]))
        if rng is None:
            # a rank the checkpoint has no state of (another rank count): a stream of its own
            seed = int(np.random.SeedSequence([self.task.cfg.seed, state["iter"]]).generate_state(1)[0])
            torch.manual_seed(seed)
            self.task.rng.bit_generator.state = np.random.default_rng(seed).bit_generator.state
            if self.alg.koopman is not None:
                self.alg.koopman.rng = np.random.default_rng([seed, 1])
            return {}
        # RNG states are CPU byte tensors whatever map_location moved them to
        torch.set_rng_state(rng["torch"].cpu())
        cuda_rng = rng.get("torch_cuda")
        if cuda_rng is not None and self._uses_cuda():
            # on cuda, PPO's minibatch order and the action noise draw from this
            torch.cuda.set_rng_state(cuda_rng.cpu(), self._cuda_device())
        self.task.rng.bit_generator.state = rng["numpy_task"]
        if own is not None and self.alg.koopman is not None:
            self.alg.koopman.rng.bit_generator.state = own["rng"]
        return {}

    def _rank_view(self, state: dict) -> tuple[dict, dict | None, dict | None]:
        """This rank's part of a checkpoint: the learner state to load, the RNG
        states (None: none saved for it) and its Koopman sampler state. The rule
        for another rank count than the checkpoint's (README "Training on several
        processes"): the learner, the curricula and the per-env task state carry
        over; rank 0 takes the saved RNG states of rank 0, the others fresh
        streams; the Koopman replays start empty and refill (its update waits
        until every rank's holds a minibatch)."""
        saved_world = int(state.get("world_size", 1))
        alg = state["alg"]
        if saved_world == self.world.size and "ranks" in state:
            mine = state["ranks"][self.world.rank]
            if alg.get("koopman") is not None and mine["koopman"] is not None:
                alg = {**alg, "koopman": {**alg["koopman"], "replay": mine["koopman"]["replay"]}}
            return alg, mine["rng"], mine["koopman"]
        if saved_world != self.world.size:
            saved_replays = [alg.get("koopman") and alg["koopman"].get("replay")] + [
                r["koopman"] and r["koopman"]["replay"] for r in state.get("ranks", [])
            ]
            if alg.get("koopman") is not None and any(r is not None for r in saved_replays):
                self.say(
                    f"[skoop] the checkpoint's Koopman replay was filled by {saved_world} rank(s), this run has "
                    f"{self.world.size}: each rank's replay refills from its own envs"
                )
                alg = {**alg, "koopman": {**alg["koopman"], "replay": None}}
            if self.world.distributed and alg.get("koopman") is not None and self.world.rank:
                # what the run had staged for the normaliser joins once, from rank 0
                normalizer = dict(alg["koopman"]["normalizer"])
                normalizer.pop("_extra_state", None)
                alg = {**alg, "koopman": {**alg["koopman"], "normalizer": normalizer}}
        return alg, state["rng"] if self.world.main else None, None

    def _rank_task_state(self, task_state: dict) -> dict:
        """The task's saved state with each per-env entry cut to this rank's slice."""
        if not self.world.distributed:
            return task_state
        n = self.env.num_envs
        out = dict(task_state)
        for key in self.task.per_env_state:
            values = np.asarray(task_state[key])
            if len(values) != n * self.world.size:
                raise ValueError(f"the checkpoint's {key} holds {len(values)} envs, this run {n * self.world.size}")
            out[key] = values[self.world.rank * n : (self.world.rank + 1) * n]
        return out

    def apply_learning_rates(self, cfg: TrainConfig, restart_adaptive: bool) -> None:
        """After loading a checkpoint: the learning rates of `cfg` (config.yaml)
        are the ones that run, not the optimisers' saved ones. An adaptive PPO
        schedule keeps the rate it had reached, unless `restart_adaptive`
        (the resume set a new ppo.learning_rate to start from)."""
        if cfg.ppo.schedule == "fixed" or restart_adaptive:
            self.alg.learning_rate = cfg.ppo.learning_rate
            for group in self.alg.optimizer.param_groups:
                group["lr"] = cfg.ppo.learning_rate
        if self.alg.koopman is not None:
            for group in self.alg.koopman.optimizer.param_groups:
                group["lr"] = cfg.koopman.learning_rate

    def save_interrupted(self, path: Path) -> None:
        """The checkpoint at a Ctrl-C. Inside an update, part of its minibatches
        are applied: then the learner of the last finished iteration (kept for
        a divergence) goes in, with the Koopman replay as it is now and the
        interrupted rollout's states staged for the normaliser. Rank 0 writes."""
        if not self.world.main:
            return
        if not self.alg.mid_update or self.last_good is None:
            self.write_checkpoint(path)
            return
        alg = dict(self.last_good["alg"])
        if alg.get("koopman") is not None and self.alg.koopman is not None:
            koopman = dict(alg["koopman"])
            if self.alg.koopman.cfg.save_replay:
                koopman["replay"] = self.alg.koopman.replay.state_dict()
            # the interrupted rollout's states, staged again (the replay holds them too)
            koopman["normalizer"] = {**koopman["normalizer"], "_extra_state": self.alg.staged_at_update}
            alg["koopman"] = koopman
        self._save_as_latest(self.checkpoint(alg, self.last_good["iter"]), path)

    def save_last_good(self, path: Path) -> bool:
        """Write the last finite learner state (from the iteration before a divergence); rank 0 writes."""
        if self.last_good is None or not self.world.main:
            return False
        atomic_save(self.checkpoint(self.last_good["alg"], self.last_good["iter"]), path)
        return True
