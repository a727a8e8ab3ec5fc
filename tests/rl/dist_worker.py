"""One rank of a two-rank run, started by torchrun in tests/rl/test_distributed.py:
`torchrun --standalone --nproc_per_node N tests/rl/dist_worker.py OUT ALGO ITERATIONS [key=value ...]`
trains through skoop's own build path, then writes this rank's learner,
task and RNG state to OUT/rank<r>.pt (with the actor it started from)."""

import copy
import sys
from pathlib import Path

import torch

from skoop import distributed
from skoop.rl.config import apply_overrides, default_config
from skoop.rl.train import build


def main(out: str, algo: str, iterations: str, *overrides: str) -> None:
    world = distributed.World.from_environment()
    cfg = default_config("stand-dance", algo)
    cfg.iterations = int(iterations)
    apply_overrides(cfg, list(overrides))
    cfg.sync_env()
    distributed.start(world, cfg.device)
    try:
        runner = build(distributed.rank_config(cfg, world), Path(out) / "run", world)
        runner.warm_up()
        initial_actor = copy.deepcopy(runner.alg.actor.state_dict())  # rank 0's is every rank's from here
        runner.learn(cfg.iterations)
        k = runner.alg.koopman
        torch.save(
            {
                "alg": runner.alg.save(include_replay=False),
                "initial_actor": initial_actor,
                "task": runner.task.training_state(),
                "task_rng": runner.task.rng.bit_generator.state,
                "koopman_updates": None if k is None else k.updates,
            },
            Path(out) / f"rank{world.rank}.pt",
        )
    finally:
        distributed.stop()


if __name__ == "__main__":
    main(*sys.argv[1:])
