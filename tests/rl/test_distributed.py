"""Training on several ranks (skoop.distributed) on the CPU with Gloo: two
processes of one run stay identical; the normaliser, the gradients and the
curricula are those of all ranks' envs; rank 0 writes; a checkpoint resumes on
another rank count; a stop on one rank stops all; a lost rank is reported."""

import os
import signal
import socket
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
import torch.distributed as dist
import torch.multiprocessing as mp

from skoop import distributed
from skoop.distributed import World, rank_config, rank_seed
from skoop.envs import make_task
from skoop.envs.tasks.stand_dance import StandDanceConfig
from skoop.koopman.normalizer import RunningNormalizer
from skoop.rl.config import apply_overrides, default_config
from skoop.rl.train import EXIT_INTERRUPTED, EXIT_LOST_RANK, latest_checkpoint
from tests.processes import default_sigint
from tests.rl.tiny import TINY

WORKER = Path(__file__).with_name("dist_worker.py")


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def rank_environment(rank: int, size: int, port: int) -> dict[str, str]:
    """What torchrun sets for a rank, so a test can start (and stop) each one itself."""
    return {
        **os.environ,
        "MASTER_ADDR": "127.0.0.1",
        "MASTER_PORT": str(port),
        "WORLD_SIZE": str(size),
        "RANK": str(rank),
        "LOCAL_RANK": str(rank),
        "LOCAL_WORLD_SIZE": str(size),
        "PYTHONUNBUFFERED": "1",
        "SKOOP_DIST_TIMEOUT_S": "60",
    }


def torchrun(*args: str, timeout: int = 300) -> subprocess.CompletedProcess:
    cmd = [sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc_per_node", "2", *args]
    return subprocess.run(
        cmd, capture_output=True, text=True, timeout=timeout, env={**os.environ, "OMP_NUM_THREADS": "1"}
    )


# --- the world and each rank's share of the run


def test_world_comes_from_torchrun_environment():
    w = World.from_environment({"WORLD_SIZE": "4", "RANK": "3", "LOCAL_RANK": "1", "LOCAL_WORLD_SIZE": "2"})
    assert (w.size, w.rank, w.local_rank, w.local_size, w.distributed, w.main) == (4, 3, 1, 2, True, False)
    alone = World.from_environment({})
    assert (alone.size, alone.rank, alone.distributed, alone.main) == (1, 0, False, True)


@pytest.mark.parametrize(
    "environ",
    [{"WORLD_SIZE": "2", "RANK": "2"}, {"WORLD_SIZE": "two"}, {"WORLD_SIZE": "2", "RANK": "0", "LOCAL_RANK": "3"}],
)
def test_inconsistent_environment_is_named(environ):
    with pytest.raises(ValueError, match="WORLD_SIZE"):
        World.from_environment(environ)


def test_rank_seeds_are_distinct_streams():
    assert rank_seed(7, 0) == 7  # a one-process run keeps its seed
    seeds = {rank_seed(s, r) for s in range(4) for r in range(4)}
    assert len(seeds) == 16  # seed 0's rank 1 is not seed 1's rank 0


def test_rank_config_splits_the_run():
    cfg = default_config("stand-dance", "skoop")
    apply_overrides(cfg, ["num_envs=16", "koopman.replay_capacity=1600", "koopman.batch_size=32", "seed=3"])
    cfg.sync_env()
    assert rank_config(cfg, World()) is cfg
    r1 = rank_config(cfg, World(size=2, rank=1, local_rank=1, local_size=2))
    assert (r1.num_envs, r1.env.num_envs, r1.koopman.replay_capacity, r1.koopman.batch_size) == (8, 8, 800, 16)
    assert r1.seed == r1.env.seed == rank_seed(3, 1) and r1.koopman.seed == rank_seed(cfg.koopman.seed, 1)
    assert r1.env.sim_threads >= 1 and cfg.num_envs == 16  # the run's own config is untouched


def test_uneven_split_is_refused():
    cfg = default_config("stand-dance", "ppo")
    cfg.num_envs = 15
    with pytest.raises(ValueError, match="num_envs=15 does not split evenly over 2 ranks"):
        rank_config(cfg, World(size=2, rank=0, local_rank=0, local_size=2))


def test_cuda_device_index_must_be_the_local_rank():
    w = World(size=2, rank=1, local_rank=1, local_size=2)
    assert distributed.device_for(w, "cuda") == "cuda:1"
    assert distributed.device_for(w, "cpu") == "cpu"
    with pytest.raises(ValueError, match="each rank uses its own GPU"):
        distributed.device_for(w, "cuda:0")


@pytest.mark.parametrize("value", ["0", "-3", "soon"])
def test_bad_timeout_is_named(value):
    with pytest.raises(ValueError, match="SKOOP_DIST_TIMEOUT_S"):
        distributed.timeout_seconds({"SKOOP_DIST_TIMEOUT_S": value})


# --- collectives on two Gloo processes


def _two_ranks(fn, *args) -> None:
    mp.spawn(_rank_entry, args=(fn, free_port(), args), nprocs=2, join=True)


def _rank_entry(rank: int, fn, port: int, args) -> None:
    torch.set_num_threads(1)
    dist.init_process_group("gloo", init_method=f"tcp://127.0.0.1:{port}", rank=rank, world_size=2)
    try:
        fn(rank, *args)
    finally:
        dist.destroy_process_group()


def _stage_halves(rank: int, data: np.ndarray, out: Path) -> None:
    n = RunningNormalizer(data.shape[-1])
    n.group = dist.group.WORLD
    half = data.shape[1] // 2
    for step in data:  # each rank stages its envs' states at every step
        n.stage(step[rank * half : (rank + 1) * half])
    n.commit()
    torch.save({k: v for k, v in n.state_dict().items() if isinstance(v, torch.Tensor)}, out / f"rank{rank}.pt")


def test_normaliser_merges_every_ranks_states(tmp_path):
    """Two ranks of 3 envs each give the statistics of one process with all 6."""
    data = np.random.default_rng(0).normal(3.0, 2.0, size=(5, 6, 4)) * [1, 10, 0.1, 1]
    _two_ranks(_stage_halves, data, tmp_path)
    alone = RunningNormalizer(4)
    for step in data:
        alone.stage(step)
    alone.commit()
    for rank in (0, 1):
        got = torch.load(tmp_path / f"rank{rank}.pt")
        assert got["count"].item() == 30
        torch.testing.assert_close(got["mean"], alone.mean, rtol=0, atol=1e-12)
        torch.testing.assert_close(got["m2"], alone.m2, rtol=1e-12, atol=1e-12)


def _half_batch_gradients(rank: int, out: Path) -> None:
    torch.manual_seed(0)
    model = torch.nn.Sequential(torch.nn.Linear(5, 7), torch.nn.Tanh(), torch.nn.Linear(7, 1)).double()
    x = torch.randn(12, 5, dtype=torch.float64, generator=torch.Generator().manual_seed(1))
    mine = x[rank * 6 : (rank + 1) * 6]
    loss = model(mine).pow(2).mean()
    loss.backward()
    mean_loss = distributed.average_gradients(model.parameters(), loss)
    torch.save({"loss": mean_loss, "grads": [p.grad for p in model.parameters()]}, out / f"rank{rank}.pt")


def test_gradients_of_half_batches_average_to_the_whole_batch(tmp_path):
    _two_ranks(_half_batch_gradients, tmp_path)
    torch.manual_seed(0)
    model = torch.nn.Sequential(torch.nn.Linear(5, 7), torch.nn.Tanh(), torch.nn.Linear(7, 1)).double()
    x = torch.randn(12, 5, dtype=torch.float64, generator=torch.Generator().manual_seed(1))
    loss = model(x).pow(2).mean()
    loss.backward()
    for rank in (0, 1):
        got = torch.load(tmp_path / f"rank{rank}.pt")
        torch.testing.assert_close(got["loss"], loss.detach(), rtol=1e-12, atol=0)
        for g, p in zip(got["grads"], model.parameters(), strict=True):
            torch.testing.assert_close(g, p.grad, rtol=1e-12, atol=1e-15)


def test_reward_curriculum_decides_from_every_ranks_episodes():
    """At a check step without an ended episode here, another rank's good
    episode still raises the penalties, on every rank alike."""
    cfg = StandDanceConfig(num_envs=2, seed=0)
    task = make_task("stand-dance", cfg)
    rc = task.cfg.reward_curriculum
    before = task.curriculum_scale
    task.common_step = rc.every_steps
    task._handle_resets(np.zeros(0, dtype=np.int64))
    assert task.curriculum_scale == before  # alone: nothing ended, nothing to decide
    task.rank_sum = lambda v: np.asarray(v) + [10 * rc.threshold, 1]  # another rank: one episode, well above
    task._handle_resets(np.zeros(0, dtype=np.int64))
    assert task.curriculum_scale == pytest.approx(min(1.0, before + rc.step))


# --- whole runs


def _compare_identical(a, b, path="") -> list[str]:
    """Paths where two saved states differ (tensors exactly)."""
    if isinstance(a, torch.Tensor):
        return [] if torch.equal(a, b) else [path]
    if isinstance(a, np.ndarray):
        return [] if np.array_equal(a, b) else [path]
    if isinstance(a, dict):
        return [d for k in a for d in _compare_identical(a[k], b[k], f"{path}.{k}")]
    if isinstance(a, list | tuple):
        return [d for i, (x, y) in enumerate(zip(a, b, strict=True)) for d in _compare_identical(x, y, f"{path}[{i}]")]
    return [] if a == b else [path]


@pytest.mark.parametrize("background", ["true", "false"])
def test_two_ranks_stay_identical(tmp_path, background):
    """After 4 iterations of skoop on two ranks, with the Koopman update on its
    thread or after PPO's: actor, critic, Koopman model, optimisers and
    normaliser are equal to the last bit, while the ranks stepped different envs."""
    overrides = [*TINY, "seed=5", f"koopman.background_update={background}", "env.sim_threads=1"]
    done = torchrun(str(WORKER), str(tmp_path), "skoop", "4", *overrides)
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    r0, r1 = (torch.load(tmp_path / f"rank{r}.pt", weights_only=False) for r in (0, 1))
    for state in (r0, r1):
        koopman = state["alg"]["koopman"]
        koopman.pop("rng")  # each rank samples its own replay
        assert koopman["replay"] is None
    assert _compare_identical(r0["alg"], r1["alg"]) == []
    assert _compare_identical(r0["task"], r1["task"]) == []  # the curricula
    assert r0["task_rng"] != r1["task_rng"]  # two streams of envs, not one twice
    assert r0["koopman_updates"] == r1["koopman_updates"] == 4 * 2  # minibatches_per_iteration=2
    moved = [k for k, v in r0["initial_actor"].items() if not torch.equal(v, r0["alg"]["actor_state_dict"][k])]
    assert moved  # it trained


def test_torchrun_trains_and_resumes_on_other_rank_counts(tmp_path):
    """walk-slope (per-env terrain levels) with ppo: 2 ranks, then 1 process,
    then 2 ranks again; rank 0 alone writes."""
    run = tmp_path / "run"
    common = [*TINY, "save_interval=1", "env.sim_threads=1"]
    first = torchrun(
        "-m",
        "skoop",
        "train",
        "--task",
        "walk-slope",
        "--algo",
        "ppo",
        "--run-dir",
        str(run),
        "--iterations",
        "3",
        *common,
    )
    assert first.returncode == 0, first.stdout[-3000:] + first.stderr[-3000:]
    assert "8 envs on 2 ranks (4 each)" in first.stdout
    assert len(list(run.glob("events.out.tfevents*"))) == 1
    assert first.stdout.count("[it     3/3]") == 1  # one progress report, rank 0's
    state = torch.load(latest_checkpoint(run), weights_only=False)
    assert state["world_size"] == 2 and len(state["ranks"]) == 2 and state["iter"] == 2
    assert len(state["task"]["level"]) == 8  # both ranks' envs
    alone = subprocess.run(
        [sys.executable, "-m", "skoop", "train", "--resume", str(run), "--iterations", "5"],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert alone.returncode == 0, alone.stdout[-3000:] + alone.stderr[-3000:]
    assert torch.load(latest_checkpoint(run), weights_only=False)["iter"] == 4
    again = torchrun("-m", "skoop", "train", "--resume", str(run), "--iterations", "7")
    assert again.returncode == 0, again.stdout[-3000:] + again.stderr[-3000:]
    final = torch.load(latest_checkpoint(run), weights_only=False)
    assert final["iter"] == 6 and final["world_size"] == 2


def _start_ranks(run: Path, iterations: int = 300, timeout_s: int = 60) -> list[subprocess.Popen]:
    port = free_port()
    cmd = [
        sys.executable,
        "-m",
        "skoop",
        "train",
        "--algo",
        "skoop",
        "--run-dir",
        str(run),
        "--iterations",
        str(iterations),
        *TINY,
        "save_interval=1000",
        "env.sim_threads=1",
    ]
    return [
        subprocess.Popen(
            cmd,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
            env=rank_environment(rank, 2, port) | {"SKOOP_DIST_TIMEOUT_S": str(timeout_s)},
            preexec_fn=default_sigint,
        )
        for rank in (0, 1)
    ]


def _wait_for_iteration(proc: subprocess.Popen, it: int) -> list[str]:
    lines = []
    assert proc.stdout is not None
    for line in proc.stdout:
        lines.append(line)
        if line.startswith(f"[it {it:>5}/"):
            return lines
    raise AssertionError(f"rank 0 ended before iteration {it}:\n" + "".join(lines))


def test_a_stop_on_one_rank_stops_all_with_one_checkpoint(tmp_path):
    rank0, rank1 = _start_ranks(tmp_path)
    lines = _wait_for_iteration(rank0, 2)
    rank1.send_signal(signal.SIGTERM)  # a scheduler stopping one process
    out0, _ = rank0.communicate(timeout=120)
    out1, _ = rank1.communicate(timeout=120)
    assert rank0.returncode == rank1.returncode == EXIT_INTERRUPTED, "".join(lines) + out0 + out1
    assert "interrupted: checkpoint of iteration" in out0
    state = torch.load(latest_checkpoint(tmp_path), weights_only=False)
    assert state["iter"] >= 1 and len(state["ranks"]) == 2
    assert len(list(tmp_path.glob("model_*.pt"))) == 2  # iteration 0's and the stop's


def test_a_lost_rank_is_reported_not_waited_for(tmp_path):
    rank0, rank1 = _start_ranks(tmp_path)
    lines = _wait_for_iteration(rank0, 2)
    rank1.kill()
    rank1.wait(timeout=30)
    out0, _ = rank0.communicate(timeout=120)  # well before the collectives' 60 s timeout in practice
    assert rank0.returncode == EXIT_LOST_RANK, "".join(lines) + out0
    assert "rank 0: lost the other ranks" in out0 and "checkpoint of iteration" in out0
    assert torch.load(latest_checkpoint(tmp_path), weights_only=False)["iter"] >= 1


def test_a_hanging_rank_times_out(tmp_path):
    """A rank that stops answering (SIGSTOP) without closing its connections:
    the collectives' timeout ends the wait."""
    rank0, rank1 = _start_ranks(tmp_path, timeout_s=10)
    try:
        lines = _wait_for_iteration(rank0, 2)
        rank1.send_signal(signal.SIGSTOP)
        out0, _ = rank0.communicate(timeout=120)
    finally:
        rank1.kill()
        rank1.wait(timeout=30)
    assert rank0.returncode == EXIT_LOST_RANK, "".join(lines) + out0
    assert "rank 0: lost the other ranks" in out0
