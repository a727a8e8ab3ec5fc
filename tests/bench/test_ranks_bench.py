import pytest

from skoop.bench import ranks


def test_progress_lines_give_the_steady_rate():
    out = "\n".join(
        [
            "[skoop] ppo on stand-dance: 16 envs on 2 ranks (8 each)",
            "[it     1/4] return    0.008 | ep len      3 | value 0.0039 |     100 steps/s |  0.90 s/it | ETA 0:00:03",
            "[it     2/4] return    0.008 | ep len      3 | value 0.0039 |     700 steps/s |  0.90 s/it | ETA 0:00:02",
            "[it     3/4] return    0.008 | ep len      3 | value 0.0039 | koopman 1.2 |     900 steps/s |  0.90 s/it",
            "[it     4/4] return    0.008 | ep len      3 | value 0.0039 |     800 steps/s |  0.90 s/it | ETA 0:00:00",
        ]
    )
    assert ranks._steps_per_second([out], skip=1) == 800  # median of iterations 2-4
    with pytest.raises(RuntimeError, match="no timed iteration"):
        ranks._steps_per_second([out], skip=4)


def test_run_times_one_and_two_ranks():
    (r,) = ranks.run(ranks.Sizes.quick(), progress=lambda m: None)
    m = r.metrics
    assert m["steps_per_s_1_rank"] > 0 and m["steps_per_s_2_ranks"] > 0 and m["steps_per_s_2_independent"] > 0
    assert m["scaling_efficiency"] == pytest.approx(m["steps_per_s_2_ranks"] / (2 * m["steps_per_s_1_rank"]))
    assert m["ranks_vs_independent"] == pytest.approx(m["steps_per_s_2_ranks"] / m["steps_per_s_2_independent"])
    assert r.time_s == pytest.approx(2 * 24 * 8 / m["steps_per_s_2_ranks"])
