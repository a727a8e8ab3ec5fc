"""The training benchmark runs each variant and reports ratios to ppo (tiny sizes)."""

from skoop.bench import train as bench_train


def test_run_reports_ratios_and_the_rollout_ceiling():
    results = bench_train.run(bench_train.Sizes(num_envs=8, iterations=1, tiny_networks=True), progress=lambda _: None)
    subjects = [r.subject for r in results]
    assert subjects == ["ppo-eqic", "skoop", "skoop serial", "rollout step"]
    for r in results[:3]:
        assert r.metrics["ratio_to_ppo"] > 0 and r.baselines_s["ppo"] > 0
    assert results[2].met is None, "the serial variant is reported, it has no goal of its own"
    assert all(r.metrics["ratio_to_ppo_eqic"] > 0 for r in results[1:3])
    assert 0 < results[3].metrics["fraction"]
