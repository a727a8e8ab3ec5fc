"""Scaling over ranks (skoop.distributed): env-steps/s and seconds per
iteration of one `skoop train` process on one core against two ranks on one
core each, every process doing one rank's work (weak scaling: the same envs,
PPO minibatch and Koopman minibatch per process), taking turns; and, as the
ceiling, two independent runs side by side, which share the machine without
communicating. The scaling efficiency is the two ranks' throughput over twice
the one's; goal >= 0.9 (mjlab reports 0.98 from one GPU to two). Run with
``skoop bench ranks [--config PRESET.yaml]``.

The ranks are started as torchrun would start them (WORLD_SIZE, RANK, ...),
but by the benchmark itself, so that each can be pinned to its own core.
"""

from __future__ import annotations

import dataclasses
import os
import re
import socket
import statistics
import subprocess
import sys
import tempfile
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from skoop.bench.common import Result
from skoop.rl.config import apply_overrides, default_config

# the progress line of skoop train: "[it    12/14] ... |    6798 steps/s |  0.90 s/it | ETA ..."
PROGRESS = re.compile(r"^\[it\s+(\d+)/\d+\].*\|\s+(\d+) steps/s \|")


@dataclass(frozen=True)
class Sizes:
    task: str = "stand-dance"
    algos: tuple[str, ...] = ("ppo", "skoop")
    num_envs: int = 128  # per rank
    iterations: int = 10  # per run; the first `skip` are not counted
    skip: int = 2
    repeats: int = 2  # rounds of (one rank, two ranks)
    preset: tuple[str, ...] = ()  # key=value settings for every run (a --config preset)
    tiny_networks: bool = False

    @classmethod
    def quick(cls) -> Sizes:
        return cls(algos=("skoop",), num_envs=8, iterations=4, skip=1, repeats=1, tiny_networks=True)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _pinned(core: int) -> Callable[[], None]:
    def pin() -> None:
        os.sched_setaffinity(0, {core})

    return pin


def _steps_per_second(outputs: list[str], skip: int) -> float:
    """Median env-steps/s (over all ranks) of rank 0's progress lines after the first `skip`."""
    rates = [
        int(m.group(2)) for line in outputs[0].splitlines() if (m := PROGRESS.match(line)) and int(m.group(1)) > skip
    ]
    if not rates:
        raise RuntimeError("no timed iteration in the run's output:\n" + outputs[0][-2000:])
    return statistics.median(rates)


#: how the two cores are used: one process alone; two ranks of one run; two
#: independent runs side by side (what sharing the machine costs without any
#: communication: the ceiling for two ranks)
MODES = ("1 rank", "2 ranks", "2 independent")


def _train(sizes: Sizes, algo: str, mode: str, run_dir: Path, cores: list[int]) -> float:
    """Env-steps/s of `mode`, every process doing the work of one rank of
    `sizes.num_envs` envs (the split Koopman replay and minibatch scaled back up)."""
    ranks = 1 if mode == "1 rank" else 2
    world = 2 if mode == "2 ranks" else 1
    base = apply_overrides(default_config(sizes.task, algo), list(sizes.preset) + _tiny(sizes))
    settings = [
        *sizes.preset,
        *_tiny(sizes),
        f"num_envs={sizes.num_envs * world}",
        f"koopman.batch_size={base.koopman.batch_size * world}",
        f"koopman.replay_capacity={base.koopman.replay_capacity * world}",
        f"iterations={sizes.iterations}",  # after the preset, which may set its own
        "env.sim_threads=1",
        "torch_threads=1",
        f"save_interval={10**6}",
    ]
    cmd = [sys.executable, "-m", "skoop", "train", "--task", sizes.task, "--algo", algo, *settings]
    port = _free_port()
    procs = []
    for rank in range(ranks):
        env = {**os.environ, "PYTHONUNBUFFERED": "1", "OMP_NUM_THREADS": "1"}
        if world > 1:
            env |= {
                "MASTER_ADDR": "127.0.0.1",
                "MASTER_PORT": str(port),
                "WORLD_SIZE": str(world),
                "RANK": str(rank),
                "LOCAL_RANK": str(rank),
                "LOCAL_WORLD_SIZE": str(world),
            }
        own_dir = run_dir if world > 1 else run_dir / f"process{rank}"
        procs.append(
            subprocess.Popen(
                [*cmd, "--run-dir", str(own_dir)],
                stdout=subprocess.PIPE,
                stderr=subprocess.STDOUT,
                text=True,
                env=env,
                preexec_fn=_pinned(cores[rank % len(cores)]),
            )
        )
    outputs = [p.communicate()[0] for p in procs]
    for p, out in zip(procs, outputs, strict=True):
        if p.returncode != 0:
            raise RuntimeError(f"skoop train ({mode}) failed with exit code {p.returncode}:\n{out[-2000:]}")
    if world > 1:
        return _steps_per_second(outputs, sizes.skip)  # rank 0 reports all ranks' steps
    return sum(_steps_per_second([out], sizes.skip) for out in outputs)


def _tiny(sizes: Sizes) -> list[str]:
    if not sizes.tiny_networks:
        return []
    return [
        "model.hidden_dims=32,32",
        "koopman.hidden_dims=32,32",
        "koopman.batch_size=32",
        "koopman.replay_capacity=400",
    ]


def run(sizes: Sizes, seed: int = 0, threads: int = 0, progress: Callable[[str], None] = print) -> list[Result]:
    cores = sorted(os.sched_getaffinity(0))
    if len(cores) < 2:
        raise ValueError("the ranks benchmark needs two cores, one a rank")
    sizes = dataclasses.replace(sizes, preset=(*sizes.preset, f"seed={seed}"))
    results = []
    with tempfile.TemporaryDirectory(prefix="skoop-bench-ranks-") as tmp:
        for algo in sizes.algos:
            rates: dict[str, list[float]] = {mode: [] for mode in MODES}
            for repeat in range(sizes.repeats):
                for mode in MODES:
                    progress(f"[bench] {algo}: {mode}, round {repeat + 1}/{sizes.repeats}")
                    run_dir = Path(tmp) / f"{algo}-{mode.replace(' ', '-')}-{repeat}"
                    rates[mode].append(_train(sizes, algo, mode, run_dir, cores))
            one, two, apart = (statistics.median(rates[mode]) for mode in MODES)
            cfg = apply_overrides(default_config(sizes.task, algo), list(sizes.preset))
            steps = cfg.ppo.num_steps_per_env * sizes.num_envs  # per rank and iteration
            efficiency = two / (2 * one)
            results.append(
                Result(
                    case=f"{algo} on {sizes.task}: 2 ranks x {sizes.num_envs} envs, one core each, "
                    f"against 1 rank x {sizes.num_envs} envs on one core",
                    time_s=steps * 2 / two,
                    baselines_s={"1 rank": steps / one, "2 independent runs": steps * 2 / apart},
                    goal=">= 0.9 scaling efficiency (2-rank env-steps/s over twice 1 rank's)",
                    metrics={
                        "steps_per_s_1_rank": one,
                        "steps_per_s_2_ranks": two,
                        "steps_per_s_2_independent": apart,
                        "scaling_efficiency": efficiency,
                        # what two busy cores allow without communication, and the ranks' share of it
                        "independent_efficiency": apart / (2 * one),
                        "ranks_vs_independent": two / apart,
                    },
                    met=efficiency >= 0.9,
                    subject="2 ranks, seconds per iteration",
                )
            )
    return results
