"""The native benchmark's own pieces (its numbers are checked by running it, not here)."""

import numpy as np

from skoop._native import Representation
from skoop.bench import common, native
from skoop.bench.common import stand_dance_reps


def test_the_benchmarked_reflection_is_the_stand_dance_frame():
    obs, _ = stand_dance_reps(1)
    assert obs.dim == 47
    rep = Representation(obs.matrix(1))
    np.testing.assert_array_equal(rep.compose(rep).matrix(), np.eye(47))
    x = np.arange(47.0)
    y = rep.apply(x)
    assert y[1] == -1.0 and y[7] == -7.0 and y[8] == -8.0  # gravity y, command v_y, w_z
    assert y[6] == 6.0  # command v_x is unchanged
    assert y[9] == -12.0 and y[12] == -9.0  # FL hip <-> FR hip, negated
    assert (y[45], y[46]) == (46.0, 45.0)  # rear-leg clocks swap
    assert stand_dance_reps(3)[0].dim == 141


def test_numpy_controllability_baseline_is_right():
    a = np.array([[0.0, 1.0], [0.0, 0.0]])
    b = np.array([[0.0], [1.0]])
    rank, cond = native.numpy_controllability(a, b)
    assert rank == 2 and cond == 1.0


def test_run_reports_each_case():
    sizes = native.Sizes(
        tree_capacity=1000, num_envs=16, steps_per_iteration=4, replay_capacity=1600, latent_dim=8, repeats=1
    )
    results = native.run(sizes, progress=lambda _: None)
    assert len(results) == 5
    table = common.format_table(results)
    assert "numpy" in table and "goal" in table
