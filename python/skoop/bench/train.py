"""Seconds per training iteration of ppo, ppo-eqic and skoop, same envs, steps
and widths, measured in turns in the same run; each variant's end-to-end
env-steps/s against the raw physics ceiling of the same scene, measured in the
same run. Run with ``skoop bench train [--config PRESET.yaml]``.

A timed iteration is rsl-rl-lib's whole loop body, as ``skoop train`` runs it:
rollout, returns, PPO update (with the Koopman minibatches), the runner's
callbacks and logging. What ``skoop train`` adds every ``save_interval``
iterations, a checkpoint, is timed once per variant and counted per iteration.

The paper's ratios on an A100 with Isaac Gym: ppo-eqic 1.135x ppo, skoop 1.34x.
"""

from __future__ import annotations

import contextlib
import io
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from skoop.bench.common import Result
from skoop.bench.env import bench_task, raw_physics_seconds
from skoop.rl.config import apply_overrides, default_config
from skoop.rl.train import build


@dataclass(frozen=True)
class Sizes:
    task: str = "stand-dance"
    num_envs: int = 256
    iterations: int = 6  # timed rounds (one iteration of each variant), after one untimed
    # (label, variant, config overrides); ppo is the baseline. "skoop serial"
    # runs the Koopman minibatches after PPO's update instead of beside it,
    # which shows what the second thread buys
    variants: tuple[tuple[str, str, tuple[str, ...]], ...] = (
        ("ppo", "ppo", ()),
        ("ppo-eqic", "ppo-eqic", ()),
        ("skoop", "skoop", ()),
        ("skoop serial", "skoop", ("koopman.background_update=false",)),
    )
    tiny_networks: bool = False  # 32-wide networks: a smoke test, not a measurement
    device: str = "cpu"  # the policy's and learner's; physics runs on CPU threads
    # settings applied to every variant before the bench's own (a --config
    # preset flattened to key=value, e.g. configs/cpu/stand-dance.yaml)
    preset: tuple[str, ...] = ()

    @classmethod
    def quick(cls) -> Sizes:
        return cls(num_envs=16, iterations=2, tiny_networks=True)


def _runner(task: str, algo: str, num_envs: int, threads: int, overrides: list[str], run_dir: Path):
    """A runner past its warm-up and one untimed iteration, with the periodic
    checkpoints off (they are timed apart: see `_checkpoint_seconds`)."""
    cfg = apply_overrides(default_config(task, algo), [*overrides, f"num_envs={num_envs}"])
    if threads:
        apply_overrides(cfg, [f"torch_threads={threads}"])
    runner = build(cfg, run_dir)
    runner.periodic_checkpoints = False
    runner.total_iterations = 10**6
    runner.warm_up()
    runner.learn(1)
    # every learn() would open a new TensorBoard writer: one is enough, and it is not what is timed
    runner.logger.keep_writer = True
    return runner, cfg


def _interleaved(
    sizes: Sizes, threads: int, overrides: list[str], progress: Callable[[str], None]
) -> tuple[dict, dict]:
    """Seconds of each timed iteration and rollout env-steps/s, per variant.
    The variants take turns, one iteration each, in a rotating order, so that
    a change of load on a shared machine hits them alike."""
    labels = [label for label, _, _ in sizes.variants]
    with tempfile.TemporaryDirectory() as d, contextlib.redirect_stdout(io.StringIO()):
        runners = {}
        for i, (label, algo, extra) in enumerate(sizes.variants):
            progress(f"[bench train] building {label} on {sizes.task}, {sizes.num_envs} envs ...")
            runners[label] = _runner(
                sizes.task, algo, sizes.num_envs, threads, [*overrides, *extra], Path(d) / f"variant{i}"
            )
        times: dict[str, list[float]] = {label: [] for label in labels}
        for i in range(sizes.iterations):
            order = labels[i % len(labels) :] + labels[: i % len(labels)]
            for label in order:
                _sync(sizes.device)
                start = time.perf_counter()
                runners[label][0].learn(1)
                _sync(sizes.device)  # GPU work still queued belongs to this iteration
                times[label].append(time.perf_counter() - start)
            progress(
                f"[bench train] round {i + 1}/{sizes.iterations}: "
                + ", ".join(f"{a} {times[a][-1]:.2f} s" for a in labels)
            )
        checkpoint = {
            label: _checkpoint_seconds(runner, cfg, Path(d) / f"checkpoint{i}.pt")
            for i, (label, (runner, cfg)) in enumerate(runners.items())
        }
        # before the directory goes: an open TensorBoard writer flushes from its
        # own thread and may write into it while it is being removed
        for runner, _ in runners.values():
            if runner.logger.writer is not None:
                runner.logger.writer.close()
    phases = {}
    for label, (runner, cfg) in runners.items():
        collect = float(np.median(runner.logger.phase_seconds["collect"][1:]))  # [0]: the untimed iteration
        phases[label] = {
            "steps_per_iteration": cfg.ppo.num_steps_per_env * sizes.num_envs,
            "collect_s": collect,
            "learn_s": float(np.median(runner.logger.phase_seconds["learn"][1:])),
            "checkpoint_s_per_it": checkpoint[label],
        }
    return times, phases


def _checkpoint_seconds(runner, cfg, path: Path) -> float:
    """What the run's checkpoint (written every save_interval iterations, the
    Koopman replay in it unless koopman.save_replay=false) costs per iteration."""
    start = time.perf_counter()
    runner.write_checkpoint(path)
    return (time.perf_counter() - start) / cfg.save_interval


def _sync(device: str) -> None:
    if device.startswith("cuda"):
        torch.cuda.synchronize(device)


def _ratio(times: dict[str, list[float]], label: str, baseline: str) -> float:
    # each round's variants ran back to back: the median of the per-round
    # ratios is robust to the load drifting between rounds
    return float(np.median(np.asarray(times[label]) / np.asarray(times[baseline])))


#: skoop's end-to-end env-steps/s against the raw physics ceiling (ISSUES: the CPU recipe)
CEILING_FRACTION_GOAL = 0.40


def run(sizes: Sizes, seed: int = 0, threads: int = 0, progress: Callable[[str], None] = print) -> list[Result]:
    tiny = [
        "model.hidden_dims=32,32",
        "koopman.hidden_dims=32,32",
        "koopman.batch_size=64",
        "koopman.replay_capacity=2000",
    ]
    overrides = [*sizes.preset, f"seed={seed}", f"device={sizes.device}"] + (tiny if sizes.tiny_networks else [])
    labels = [label for label, _, _ in sizes.variants]
    if "ppo" not in labels:
        raise ValueError("the train benchmark needs ppo, its baseline")
    times, phases = _interleaved(sizes, threads, overrides, progress)
    # an iteration of skoop train: the timed loop body plus its share of a checkpoint
    per_it = {label: float(np.median(t)) + phases[label]["checkpoint_s_per_it"] for label, t in times.items()}
    results = []
    for label, algo, _ in sizes.variants:
        if label == "ppo":
            continue
        goal, paper = (1.05, "1.135") if algo == "ppo-eqic" else (1.10, "1.34")
        ratio = _ratio(times, label, "ppo")
        metrics = {"ratio_to_ppo": ratio, **{k: v for k, v in phases[label].items() if k != "steps_per_iteration"}}
        if algo.startswith("skoop") and "ppo-eqic" in times:
            # what the Koopman parts cost on top of the same equivariant networks
            metrics["ratio_to_ppo_eqic"] = _ratio(times, label, "ppo-eqic")
        results.append(
            Result(
                case=f"{label} vs ppo: seconds per iteration, {sizes.task}, {sizes.num_envs} envs x 24 steps, "
                f"{sizes.device}{', 32-wide networks' if sizes.tiny_networks else ''}",
                time_s=per_it[label],
                baselines_s={"ppo": per_it["ppo"]},
                goal=f"<= {goal}x ppo (paper: {paper}x)" if label == algo else "report",
                metrics=metrics,
                met=ratio <= goal if label == algo else None,
                subject=label,
            )
        )
    # the ceiling: the same scene stepped by MuJoCo alone, with the physics threads the variants used
    env = apply_overrides(default_config(sizes.task, "ppo"), list(overrides)).env
    task = bench_task(sizes.task, sizes.num_envs, seed, threads or env.sim_threads)
    actions = np.random.default_rng(seed).uniform(-0.3, 0.3, (50, sizes.num_envs, task.nj))
    raw = sizes.num_envs / raw_physics_seconds(task, actions, threads or env.sim_threads)
    for label, _algo, _ in sizes.variants:
        steps = phases[label]["steps_per_iteration"]
        end_to_end = steps / per_it[label]
        results.append(
            Result(
                case=f"{label}: end-to-end env-steps/s vs raw physics, {sizes.task}, {sizes.num_envs} envs",
                time_s=1.0 / end_to_end,
                baselines_s={"raw physics": 1.0 / raw},
                goal=f">= {CEILING_FRACTION_GOAL:.0%} of raw physics" if label == "skoop" else "report",
                metrics={
                    "steps_per_s": end_to_end,
                    "rollout_steps_per_s": steps / phases[label]["collect_s"],
                    "raw_steps_per_s": raw,
                    "fraction": end_to_end / raw,
                    # the variant's own phases (ppo's appear only here)
                    "collect_s": phases[label]["collect_s"],
                    "learn_s": phases[label]["learn_s"],
                },
                met=end_to_end / raw >= CEILING_FRACTION_GOAL if label == "skoop" else None,
                subject="env step",
            )
        )
    return results
