"""`skoop sweep`: parallel runs, resumed and skipped on a second call."""

from skoop.cli import main
from skoop.rl.train import checkpointed_iterations, load_config

from ..rl.tiny import TINY


def test_sweep_runs_resumes_and_skips(tmp_path, capsys):
    out = tmp_path / "sweep"
    args = ["sweep", "--task", "stand-dance", "--algos", "ppo,skoop", "--seeds", "3", "--jobs", "2", "--out", str(out)]
    assert main(args + ["--iterations", "1", *TINY]) == 0
    runs = [out / "ppo" / "seed3", out / "skoop" / "seed3"]
    assert [checkpointed_iterations(r) for r in runs] == [1, 1]
    cfg = load_config(runs[1])
    assert (cfg.algo, cfg.seed, cfg.num_envs, cfg.env.sim_threads, cfg.torch_threads) == ("skoop", 3, 8, 1, 1)
    capsys.readouterr()
    assert main(args + ["--iterations", "2"]) == 0  # a longer sweep continues the same runs
    printed = capsys.readouterr().out
    assert printed.count("resuming") == 2
    assert [checkpointed_iterations(r) for r in runs] == [2, 2]
    assert main(args + ["--iterations", "2"]) == 0
    assert capsys.readouterr().out.count("finished already") == 2
    assert "resumed" in (runs[0] / "train.log").read_text()


def test_a_failing_run_fails_the_sweep(tmp_path, capsys):
    out = tmp_path / "sweep"
    assert main(["sweep", "--task", "stand-dance", "--algos", "ppo", "--seeds", "0", "--iterations", "1", "--out", str(out), *TINY, "ppo.learning_rate=oops"]) == 1
    assert "FAILED" in capsys.readouterr().out


def test_unknown_variant(tmp_path, capsys):
    assert main(["sweep", "--task", "stand-dance", "--algos", "ppo,sac", "--seeds", "0", "--out", str(tmp_path)]) == 2
    assert "unknown variants ['sac']" in capsys.readouterr().err
