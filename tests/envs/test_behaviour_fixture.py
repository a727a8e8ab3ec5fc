"""Each task's seeded rollout matches the one recorded in tests/envs/fixtures
(tests/envs/behaviour.py): a refactor of the env code changes no observation,
reward term, reward, done or termination term, up to rounding (1e-12)."""

import mujoco
import numpy as np
import pytest

from skoop.envs import TASKS
from tests.envs.behaviour import fixture_path, rollout


@pytest.mark.parametrize("task", list(TASKS))
def test_rollout_matches_the_recorded_one(task):
    recorded = np.load(fixture_path(task))
    hint = (
        f"the fixture was recorded with MuJoCo {recorded['mujoco_version']}, this is {mujoco.__version__}; "
        "if the change is meant to alter behaviour, rewrite it with `python -m tests.envs.behaviour` and say so"
    )
    now = rollout(task)
    assert sorted(now) == sorted(k for k in recorded.files if k != "mujoco_version"), hint
    # causes before effects: the first mismatch reported is nearest to what changed
    order = ("termination/", "reward_term/", "reward", "done", "time_out", "obs/", "initial_obs/")
    for key, value in sorted(now.items(), key=lambda kv: next(i for i, p in enumerate(order) if kv[0].startswith(p))):
        np.testing.assert_allclose(value, recorded[key], rtol=1e-12, atol=1e-12, err_msg=f"{task} {key}: {hint}")


def test_every_termination_term_fires_in_the_fixtures():
    """So that the comparison covers each term (the time-out, at 1 000 steps, aside)."""
    for task in TASKS:
        recorded = np.load(fixture_path(task))
        terms = [k for k in recorded.files if k.startswith("termination/") and k != "termination/time_out"]
        silent = [k for k in terms if not recorded[k].any() and not k.startswith("termination/contact_")]
        assert terms and not silent, f"{task}: {silent} never fire in the recorded rollout"
