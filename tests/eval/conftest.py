"""Tiny trained runs shared by the evaluation tests (a few seconds each)."""

import pytest

from skoop.rl.config import apply_overrides, default_config
from skoop.rl.train import train

from ..rl.tiny import TINY


def _train(root, task, algo, seed):
    run_dir = root / task / algo / f"seed{seed}"
    cfg = apply_overrides(default_config(task, algo), TINY + ["iterations=2", f"seed={seed}"])
    cfg.run_dir = str(run_dir)
    assert train(cfg) == 0
    return run_dir


@pytest.fixture(scope="session")
def runs(tmp_path_factory):
    root = tmp_path_factory.mktemp("runs")
    return {
        "stand-dance": [_train(root, "stand-dance", "skoop", s) for s in (0, 1)],
        "push-door": _train(root, "push-door", "skoop-nosym", 0),
        "walk-slope": _train(root, "walk-slope", "ppo", 0),
    }
