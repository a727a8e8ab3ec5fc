"""Training across processes with torch.distributed, as torchrun starts them:

    torchrun --nproc_per_node N [--nnodes M ...] -m skoop train ...

The run's configuration describes the experiment, the launch only spreads it:
``num_envs`` is the total over all ranks, each rank steps its slice
(``num_envs / world size``) with a seed stream of its own, and the Koopman
replay and minibatch are split the same way, so that N ranks learn as one
process with all the envs would (gradients of equal-sized minibatches
averaged). Gloo runs the collectives on the CPU, NCCL with ``--device cuda``
(each rank on its LOCAL_RANK's GPU).

Kept identical on every rank: actor, critic, the Koopman model and their
optimisers (broadcast at the start; every PPO and Koopman minibatch's
gradients averaged: rsl-rl-lib's PPO reduces its own, the Koopman trainer its
own, over a process group of its own because it may run on a second thread
while PPO's collectives run on the first); the Koopman normaliser (every
rank's staged states merged at each commit); the task curricula (their
statistics summed over ranks, see :class:`RankSum`). Each rank keeps its own
prioritised replay: priorities, and the importance weights normalised by the
largest one, are those of its own windows.

Rank 0 alone writes config.yaml, logs and checkpoints; what differs between
ranks (RNG states, per-env task state such as terrain levels, the Koopman
replays) is gathered into rank 0's checkpoint. A stop (SIGTERM or Ctrl-C on
any rank) is agreed at the end of each iteration, so every rank stops after the
same one and the checkpoint is written once.
"""

from __future__ import annotations

import copy
import datetime
import os
import signal
import threading
import traceback
from collections.abc import Callable, Iterable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
import torch
import torch.distributed as dist

if TYPE_CHECKING:
    from skoop.rl.config import TrainConfig

#: seconds a collective waits for the other ranks before failing (a rank that
#: died or hangs); SKOOP_DIST_TIMEOUT_S overrides it
DEFAULT_TIMEOUT_S = 600.0


@dataclass(frozen=True)
class World:
    """This process's place among the ranks, from torchrun's environment."""

    size: int = 1
    rank: int = 0
    local_rank: int = 0
    local_size: int = 1

    @classmethod
    def from_environment(cls, environ: dict[str, str] | None = None) -> World:
        env = os.environ if environ is None else environ
        try:
            size = int(env.get("WORLD_SIZE", "1"))
            rank = int(env.get("RANK", "0"))
            local_rank = int(env.get("LOCAL_RANK", "0"))
            local_size = int(env.get("LOCAL_WORLD_SIZE", str(size)))
        except ValueError as e:
            raise ValueError(f"WORLD_SIZE, RANK, LOCAL_RANK and LOCAL_WORLD_SIZE must be integers ({e})") from None
        if size < 1 or not 0 <= rank < size or not 0 <= local_rank < local_size or local_size > size:
            raise ValueError(
                f"inconsistent torchrun environment: WORLD_SIZE={size} RANK={rank} "
                f"LOCAL_RANK={local_rank} LOCAL_WORLD_SIZE={local_size}"
            )
        return cls(size, rank, local_rank, local_size)

    @property
    def distributed(self) -> bool:
        return self.size > 1

    @property
    def main(self) -> bool:
        return self.rank == 0


def timeout_seconds(environ: dict[str, str] | None = None) -> float:
    env = os.environ if environ is None else environ
    raw = env.get("SKOOP_DIST_TIMEOUT_S")
    if raw is None:
        return DEFAULT_TIMEOUT_S
    try:
        value = float(raw)
    except ValueError:
        value = -1.0
    if not value > 0:
        raise ValueError(f"SKOOP_DIST_TIMEOUT_S must be a positive number of seconds, got {raw!r}")
    return value


def device_for(world: World, device: str) -> str:
    """The rank's device: its LOCAL_RANK's GPU for cuda (a given index must be it)."""
    d = torch.device(device)
    if d.type != "cuda" or not world.distributed:
        return device
    if d.index is not None and d.index != world.local_rank:
        raise ValueError(
            f"--device {device} on local rank {world.local_rank}: each rank uses its own GPU, "
            "give --device cuda and the ranks take cuda:LOCAL_RANK"
        )
    return f"cuda:{world.local_rank}"


def start(world: World, device: str) -> None:
    """Join the other ranks: NCCL on CUDA, Gloo on the CPU."""
    if not world.distributed or dist.is_initialized():
        return
    backend = "nccl" if torch.device(device).type == "cuda" else "gloo"
    if backend == "nccl":
        torch.cuda.set_device(world.local_rank)
    dist.init_process_group(
        backend, rank=world.rank, world_size=world.size, timeout=datetime.timedelta(seconds=timeout_seconds())
    )


def new_group() -> Any:
    """A process group of all ranks with the same collective timeout as the
    default one (torch's own default for new groups is 30 minutes)."""
    return dist.new_group(timeout=datetime.timedelta(seconds=timeout_seconds()))


def stop() -> None:
    if dist.is_initialized():
        dist.destroy_process_group()


def rank_seed(seed: int, rank: int) -> int:
    """Rank 0 keeps the run's seed (a one-process run is unchanged); the others
    draw theirs from it, so that runs of different seeds never share a stream."""
    if rank == 0:
        return seed
    return int(np.random.SeedSequence(seed, spawn_key=(rank,)).generate_state(1, np.uint32)[0])


def _split(total: int, parts: int, name: str) -> int:
    if total % parts:
        raise ValueError(f"{name}={total} does not split evenly over {parts} ranks")
    return total // parts


def rank_config(cfg: TrainConfig, world: World) -> TrainConfig:
    """The configuration one rank runs: its slice of the envs and of the Koopman
    replay and minibatch, its seeds, its device and its share of the cores."""
    if not world.distributed:
        return cfg
    out = copy.deepcopy(cfg)
    out.num_envs = _split(cfg.num_envs, world.size, "num_envs")
    out.seed = rank_seed(cfg.seed, world.rank)
    out.koopman.seed = rank_seed(cfg.koopman.seed, world.rank)
    if cfg.variant.koopman is not None:
        out.koopman.replay_capacity = _split(cfg.koopman.replay_capacity, world.size, "koopman.replay_capacity")
        out.koopman.batch_size = _split(cfg.koopman.batch_size, world.size, "koopman.batch_size")
    out.device = device_for(world, cfg.device)
    if cfg.env.sim_threads == 0:  # "all cores": this node's cores shared by its ranks
        out.env.sim_threads = max(1, (os.cpu_count() or 1) // world.local_size)
    out.sync_env()
    return out


def _collective_device() -> torch.device:
    if dist.get_backend() == "nccl":
        return torch.device("cuda", torch.cuda.current_device())
    return torch.device("cpu")


class RankSum:
    """Sums of numpy statistics over all ranks, for the task's curricula: a
    decision about all envs (promote the commands, raise the penalties) is
    taken from every rank's episodes, the same on each. Every rank must call
    it at the same env steps."""

    def __init__(self, group: Any = None):
        self.group = group

    def __call__(self, values: np.ndarray) -> np.ndarray:
        t = torch.as_tensor(np.asarray(values, dtype=np.float64), device=_collective_device())
        dist.all_reduce(t, op=dist.ReduceOp.SUM, group=self.group)
        return t.cpu().numpy()


def average_gradients(params: Iterable[torch.nn.Parameter], loss: torch.Tensor, group: Any = None) -> torch.Tensor:
    """Average the gradients of `params` over the ranks of `group` and return
    the mean of their scalar `loss`es, in one flat buffer (the Koopman model's
    gradients are small). A non-finite loss on any rank makes the mean
    non-finite on every rank, so all of them stop together."""
    grads = [p.grad for p in params if p.grad is not None]
    flat = torch.cat([g.reshape(-1) for g in grads] + [loss.detach().reshape(1).to(grads[0] if grads else loss)])
    dist.all_reduce(flat, op=dist.ReduceOp.SUM, group=group)
    flat /= dist.get_world_size(group)
    offset = 0
    for g in grads:
        g.copy_(flat[offset : offset + g.numel()].view_as(g))
        offset += g.numel()
    return flat[-1]


def broadcast_state(module: torch.nn.Module, group: Any = None) -> None:
    """Rank 0's parameters and buffers onto every rank (the groups here hold all ranks)."""
    for value in module.state_dict().values():
        if isinstance(value, torch.Tensor):  # not a module's extra state
            dist.broadcast(value, src=0, group=group)


def merged_summaries(count: float, mean: np.ndarray, m2: np.ndarray, group: Any, merge) -> tuple:
    """Every rank's (count, mean, sum of squared deviations), merged in rank
    order with `merge` (the normaliser's parallel Welford step): the summary of
    all ranks' data, the same on each."""
    local = torch.as_tensor(np.concatenate([[count], mean, m2]), dtype=torch.float64, device=_collective_device())
    parts = [torch.empty_like(local) for _ in range(dist.get_world_size(group))]
    dist.all_gather(parts, local, group=group)
    dim = len(mean)
    total, total_mean, total_m2 = 0.0, np.zeros(dim), np.zeros(dim)
    for part in parts:
        p = part.cpu().numpy()
        if p[0] > 0:
            total, total_mean, total_m2 = merge(total, total_mean, total_m2, p[0], p[1 : 1 + dim], p[1 + dim :])
    return total, total_mean, total_m2


def broadcast_object(obj: Any, group: Any = None) -> Any:
    """Rank 0's `obj` on every rank."""
    box = [obj if dist.get_rank() == 0 else None]
    dist.broadcast_object_list(box, src=0, group=group)
    return box[0]


def gather_to_main(obj: Any, group: Any = None) -> list[Any] | None:
    """Every rank's `obj`, in rank order, on rank 0 (None elsewhere)."""
    out: list[Any] | None = [None] * dist.get_world_size(group) if dist.get_rank() == 0 else None
    dist.gather_object(obj, out, dst=0, group=group)
    return out


def any_rank(flag: bool, group: Any = None) -> bool:
    """Whether `flag` is set on any rank."""
    t = torch.tensor([1.0 if flag else 0.0], device=_collective_device())
    dist.all_reduce(t, op=dist.ReduceOp.MAX, group=group)
    return bool(t.item() > 0)


def all_ranks(flag: bool, group: Any = None) -> bool:
    """Whether `flag` is set on every rank."""
    return not any_rank(not flag, group)


class StopRequest:
    """SIGTERM and SIGINT noted, not raised: a rank interrupted inside a
    collective would leave the others waiting for it. The runner asks every
    rank at the end of each iteration (:func:`any_rank`) and all stop there."""

    def __init__(self) -> None:
        self.requested = False

    def _note(self, signum: int, frame: Any) -> None:
        self.requested = True

    @contextmanager
    def installed(self) -> Iterator[StopRequest]:
        if threading.current_thread() is not threading.main_thread():
            yield self
            return
        previous = {s: signal.signal(s, self._note) for s in (signal.SIGTERM, signal.SIGINT)}
        try:
            yield self
        finally:
            for s, handler in previous.items():
                signal.signal(s, signal.SIG_DFL if handler is None else handler)


def main_result(fn: Callable[[], Any]) -> Any:
    """`fn()` run on rank 0 and its result on every rank; what it raised is
    raised on every rank, so that no rank waits for one that has failed.
    Without ranks, just `fn()`."""
    if not dist.is_initialized():
        return fn()
    outcome: tuple[bool, Any] | None = None
    if dist.get_rank() == 0:
        try:
            outcome = (True, fn())
        except Exception as e:  # any failure of fn: every rank must hear of it
            outcome = (False, e)
    ok, value = broadcast_object(outcome)
    if not ok:
        raise value
    return value


def failed_collective(error: BaseException) -> bool:
    """Whether `error` came out of a torch.distributed call (Gloo reports a
    peer that died or timed out as a plain RuntimeError)."""
    if isinstance(error, dist.DistError):
        return True
    tb = traceback.extract_tb(error.__traceback__)
    return any(f"torch{os.sep}distributed{os.sep}" in frame.filename for frame in tb)
