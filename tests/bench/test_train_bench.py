"""The training benchmark runs each variant and reports ratios to ppo and
each variant's share of the raw physics ceiling (tiny sizes)."""

from skoop.bench import train as bench_train


def test_run_reports_ratios_phases_and_the_ceiling():
    results = bench_train.run(bench_train.Sizes(num_envs=8, iterations=1, tiny_networks=True), progress=lambda _: None)
    subjects = [r.subject for r in results]
    assert subjects == ["ppo-eqic", "skoop", "skoop serial"] + ["env step"] * 4
    for r in results[:3]:
        assert r.metrics["ratio_to_ppo"] > 0 and r.baselines_s["ppo"] > 0
        assert r.metrics["collect_s"] > 0 and r.metrics["learn_s"] > 0 and r.metrics["checkpoint_s_per_it"] > 0
    assert results[2].met is None, "the serial variant is reported, it has no goal of its own"
    assert all(r.metrics["ratio_to_ppo_eqic"] > 0 for r in results[1:3])
    ceiling = {r.case.split(":")[0]: r for r in results[3:]}
    assert set(ceiling) == {"ppo", "ppo-eqic", "skoop", "skoop serial"}
    for label, r in ceiling.items():
        m = r.metrics
        assert 0 < m["fraction"] and abs(m["fraction"] - m["steps_per_s"] / m["raw_steps_per_s"]) < 1e-12
        assert m["rollout_steps_per_s"] > m["steps_per_s"], "the rollout alone is faster than the whole iteration"
        assert m["collect_s"] > 0 and m["learn_s"] > 0
        assert (r.met is not None) == (label == "skoop"), "skoop's share of the ceiling has the goal"


def test_a_preset_reaches_every_variant(monkeypatch):
    """--config's settings are what the benchmarked runners run with."""
    sizes = bench_train.Sizes(
        num_envs=8, iterations=1, tiny_networks=True, preset=("ppo.num_learning_epochs=2", "save_interval=7")
    )
    seen = []
    real = bench_train.build

    def build(cfg, run_dir):
        seen.append((cfg.algo, cfg.ppo.num_learning_epochs, cfg.save_interval, cfg.num_envs))
        return real(cfg, run_dir)

    monkeypatch.setattr(bench_train, "build", build)
    bench_train.run(sizes, progress=lambda _: None)
    assert sorted(seen) == sorted([(a, 2, 7, 8) for a in ("ppo", "ppo-eqic", "skoop", "skoop")])
