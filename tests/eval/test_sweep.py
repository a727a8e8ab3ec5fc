"""`skoop sweep`: parallel runs, resumed and skipped on a second call,
checkpointed on Ctrl-C; never mixed up with another run."""

import signal
import subprocess
import sys
import time

import pytest

from skoop.cli import main
from skoop.rl.train import checkpointed_iterations, load_config

from ..processes import default_sigint, ignore_sigint
from ..rl.tiny import TINY


def sweep_args(out, *extra, algos="ppo", seeds="0"):
    """`skoop sweep` of stand-dance into `out`, then `extra` flags and settings."""
    return ["sweep", "--task", "stand-dance", "--algos", algos, "--seeds", seeds, "--out", str(out), *extra]


def test_sweep_runs_resumes_and_skips(tmp_path, capsys):
    out = tmp_path / "sweep"
    args = sweep_args(out, "--jobs", "2", algos="ppo,skoop", seeds="3")
    assert main(args + ["--iterations", "1", *TINY]) == 0
    runs = [out / "ppo" / "seed3", out / "skoop" / "seed3"]
    assert [checkpointed_iterations(r) for r in runs] == [1, 1]
    cfg = load_config(runs[1])
    assert (cfg.algo, cfg.seed, cfg.num_envs, cfg.env.sim_threads, cfg.torch_threads) == ("skoop", 3, 8, 1, 1)
    assert not cfg.koopman.background_update, "one compute thread per process"
    capsys.readouterr()
    assert main(args + ["--iterations", "2"]) == 0  # a longer sweep continues the same runs
    printed = capsys.readouterr().out
    assert printed.count("resuming") == 2
    assert [checkpointed_iterations(r) for r in runs] == [2, 2]
    assert main(args + ["--iterations", "2"]) == 0
    assert capsys.readouterr().out.count("finished already") == 2
    assert "resumed" in (runs[0] / "train.log").read_text()


def test_a_failing_run_fails_the_sweep(tmp_path, capsys):
    # a setting that parses but cannot run: the child refuses it (its rollout storage would not fit)
    out = tmp_path / "sweep"
    assert main(sweep_args(out, "--iterations", "1", *TINY, "ppo.num_steps_per_env=100000000")) == 1
    assert "FAILED" in capsys.readouterr().out


def test_a_bad_setting_is_refused_before_any_run_starts(tmp_path, capsys):
    out = tmp_path / "sweep"
    assert main(sweep_args(out, *TINY, "ppo.learning_rate=oops")) == 2
    assert "ppo.learning_rate must be float" in capsys.readouterr().err and not out.exists()


def test_unknown_variant(tmp_path, capsys):
    assert main(sweep_args(tmp_path, algos="ppo,sac")) == 2
    assert "unknown variants ['sac']" in capsys.readouterr().err


def test_a_directory_of_another_run_is_refused(runs, tmp_path, capsys):
    out = tmp_path / "sweep"
    other = runs["walk-slope"]  # a ppo run of walk-slope, seed 0
    (out / "ppo").mkdir(parents=True)
    (out / "ppo" / "seed0").symlink_to(other)
    assert main(sweep_args(out)) == 2
    assert "holds a run of walk-slope/ppo/seed 0" in capsys.readouterr().err


@pytest.mark.parametrize("stop", [signal.SIGINT, signal.SIGTERM])
def test_stopping_checkpoints_the_running_jobs(tmp_path, stop):
    """Ctrl-C in a terminal, or `kill` of a background sweep (SIGINT ignored)."""
    out = tmp_path / "sweep"
    cmd = [sys.executable, "-m", "skoop.cli", *sweep_args(out, "--iterations", "100000", *TINY)]
    preexec = ignore_sigint if stop == signal.SIGTERM else default_sigint
    sweep = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, preexec_fn=preexec)
    log = out / "ppo" / "seed0" / "train.log"
    deadline = time.monotonic() + 300
    while not (log.is_file() and "[it " in log.read_text()):
        assert time.monotonic() < deadline and sweep.poll() is None, "the run did not start"
        time.sleep(0.2)
    sweep.send_signal(stop)  # the trainers run in sessions of their own: the sweep forwards the stop
    _, err = sweep.communicate(timeout=300)
    assert sweep.returncode == 130
    assert "1/1 running run(s) checkpointed new progress" in err
    assert checkpointed_iterations(out / "ppo" / "seed0") >= 1


def test_sweep_through_submitits_local_executor(tmp_path, capsys):
    """--launcher slurm's path (one submitit job a run) on submitit's local executor."""
    out = tmp_path / "sweep"
    args = sweep_args(out, "--launcher", "submitit-local", "--launcher-param", "timeout_min=10", seeds="0,1")
    assert main(args + ["--iterations", "1", *TINY]) == 0
    runs = [out / "ppo" / "seed0", out / "ppo" / "seed1"]
    assert [checkpointed_iterations(r) for r in runs] == [1, 1]
    assert all("[it     1/1]" in (r / "train.log").read_text() for r in runs)
    assert any((out / "submitit").iterdir()), "the executor's job files"
    capsys.readouterr()
    assert main(args + ["--iterations", "1"]) == 0
    assert capsys.readouterr().out.count("finished already") == 2


def test_launcher_settings_are_checked(tmp_path, capsys):
    assert main(sweep_args(tmp_path, "--launcher-param", "timeout_min=5")) == 2
    assert "applies to --launcher slurm or submitit-local" in capsys.readouterr().err
    assert main(sweep_args(tmp_path, "--launcher", "submitit-local", "--launcher-param", "colour=blue")) == 2
    assert "--launcher-param: Parameter 'colour'" in capsys.readouterr().err
    assert main(sweep_args(tmp_path, "--launcher-param", "oops")) == 2
    assert "takes key=value" in capsys.readouterr().err


def test_a_cluster_jobs_stop_reaches_the_trainer(tmp_path):
    """submitit's local executor stops a job with SIGINT: the job's body passes
    it on as SIGTERM, the signal on which skoop train checkpoints."""
    child = (
        "import signal, sys, time; signal.signal(signal.SIGTERM, lambda *a: sys.exit(7)); "
        "print('up', flush=True); time.sleep(60)"
    )
    body = (
        "import sys; from pathlib import Path; from skoop.eval.sweep import TrainCommand; "
        f"sys.exit(TrainCommand([sys.executable, '-c', {child!r}], Path({str(tmp_path / 'log')!r}))())"
    )
    proc = subprocess.Popen([sys.executable, "-c", body], preexec_fn=default_sigint)
    deadline = time.monotonic() + 60
    while not ((tmp_path / "log").is_file() and "up" in (tmp_path / "log").read_text()):
        assert time.monotonic() < deadline and proc.poll() is None, "the job's command did not start"
        time.sleep(0.1)
    proc.send_signal(signal.SIGINT)
    assert proc.wait(timeout=30) == 7


def test_a_preset_applies_to_every_run_before_the_sweeps_settings(tmp_path, capsys):
    preset = tmp_path / "preset.yaml"
    preset.write_text("num_envs: 6\niterations: 50\nenv:\n  sim_threads: 0\nppo:\n  gamma: 0.97\n")
    out = tmp_path / "sweep"
    assert main(sweep_args(out, "--config", str(preset), "--iterations", "1", *TINY, algos="ppo,skoop")) == 0
    for algo in ("ppo", "skoop"):
        cfg = load_config(out / algo / "seed0")
        assert cfg.ppo.gamma == 0.97, "the preset's setting"
        # the sweep's flags and one-thread settings come after the preset's
        assert (cfg.iterations, cfg.env.sim_threads) == (1, 1)
    assert main(sweep_args(out, "--config", str(preset), *TINY, "ppo.gamma=oops")) == 2
    assert "ppo.gamma must be float" in capsys.readouterr().err
