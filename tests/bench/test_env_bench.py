"""`skoop bench env` times each robot against its own raw physics ceiling."""

import pytest

from skoop.bench import env as bench_env
from skoop.robots import ROBOTS


@pytest.mark.parametrize("robot", sorted(ROBOTS))
def test_each_robot_is_timed_against_its_own_scene(robot):
    sizes = bench_env.Sizes(robot=robot, num_envs=(8,), steps=5)
    (result,) = bench_env.run(sizes, threads=1, progress=lambda _: None)
    assert robot in result.case
    m = result.metrics
    assert m["env_steps_per_s"] > 0 and m["raw_steps_per_s"] > 0
    assert m["fraction_of_ceiling"] == pytest.approx(m["env_steps_per_s"] / m["raw_steps_per_s"])
