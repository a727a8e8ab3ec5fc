"""The `skoop` command."""

import json
import subprocess
import sys

import pytest
import torch

from skoop import cli

from .rl.tiny import TINY


def test_info_reports_versions_and_the_native_core(capsys):
    assert cli.main(["info"]) == 0
    out = capsys.readouterr().out
    assert "native core" in out and "numpy" in out


def test_bench_native_quick_writes_every_case(tmp_path, capsys):
    path = tmp_path / "bench.json"
    assert cli.main(["bench", "native", "--quick", "--json", str(path)]) == 0
    report = json.loads(path.read_text())
    cases = [r["case"] for r in report["results"]]
    for word in ["sum-tree", "SequenceReplay", "mirror", "eigvals", "controllability"]:
        assert any(word in c for c in cases), word
    for r in report["results"]:
        assert r["time_s"] > 0 and all(t > 0 for t in r["baselines_s"].values())
    assert "goal" in capsys.readouterr().out


def test_bench_nn_quick(capsys):
    assert cli.main(["bench", "nn", "--quick"]) == 0
    out = capsys.readouterr().out
    assert "EMLP" in out and "plain MLP" in out


def test_unknown_command_is_a_usage_error(capsys):
    with pytest.raises(SystemExit) as e:
        cli.main(["fly"])
    assert e.value.code == 2
    assert "invalid choice" in capsys.readouterr().err


def test_console_script_is_on_path():
    done = subprocess.run(["skoop", "--help"], capture_output=True, text=True, check=True)
    for command in (
        "train",
        "export",
        "eval",
        "analyze",
        "sim2sim",
        "sweep",
        "report",
        "play",
        "bench",
        "check-symmetry",
    ):
        assert command in done.stdout, command


def test_bench_sizes_that_do_not_apply_are_refused(capsys):
    assert cli.main(["bench", "nn", "--quick", "--num-envs", "8"]) == 2
    assert "--num-envs does not apply to the nn benchmark" in capsys.readouterr().err
    assert cli.main(["bench", "nn", "--quick", "--device", "cuda"]) == 2
    assert "--device does not apply to the nn benchmark" in capsys.readouterr().err
    assert cli.main(["bench", "env", "--quick", "--config", "configs/paper/stand-dance.yaml"]) == 2
    assert "--config does not apply to the env benchmark" in capsys.readouterr().err


@pytest.mark.skipif(torch.cuda.is_available(), reason="checks the error on a machine without a GPU")
def test_bench_train_on_cuda_without_a_gpu_says_so(capsys):
    assert cli.main(["bench", "train", "--quick", "--device", "cuda"]) == 2
    assert "torch sees no CUDA device" in capsys.readouterr().err


def test_module_entry_point():
    done = subprocess.run([sys.executable, "-m", "skoop.cli", "info"], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr


def test_train_then_export(tmp_path, capsys):
    run = tmp_path / "run"
    assert cli.main(["train", "--iterations", "2", "--num-envs", "8", "--run-dir", str(run), *TINY]) == 0
    out = capsys.readouterr().out
    assert "[it     2/2]" in out and "ETA" in out
    assert cli.main(["export", str(run)]) == 0
    assert (run / "exported" / "policy.onnx").is_file() and (run / "exported" / "policy.json").is_file()


def test_train_on_the_second_robot_and_keep_it_on_resume(tmp_path, capsys):
    import yaml

    run = tmp_path / "run"
    args = ["train", "--task", "push-door", "--robot", "go2", "--iterations", "1", "--run-dir", str(run), *TINY]
    assert cli.main(args) == 0
    assert yaml.safe_load((run / "config.yaml").read_text())["robot"] == "go2"
    assert cli.main(["train", "--resume", str(run), "--robot", "cyberdog2"]) == 2
    assert "--robot cannot change on --resume" in capsys.readouterr().err
    assert cli.main(["export", str(run)]) == 0
    spec = json.loads((run / "exported" / "policy.json").read_text())
    assert spec["robot"] == "go2" and spec["output"]["torque_limits"] == [23.7, 23.7, 45.43] * 4
    assert cli.main(["train", "--robot", "spot", "--run-dir", str(tmp_path / "spot")]) == 2
    assert "unknown robot 'spot'" in capsys.readouterr().err


def test_a_paper_preset_applies_before_overrides(tmp_path):
    from pathlib import Path

    import yaml

    preset = Path(__file__).resolve().parents[1] / "configs" / "paper" / "stand-dance.yaml"
    run = tmp_path / "run"
    assert (
        cli.main(["train", "--config", str(preset), "--run-dir", str(run), "--iterations", "1", "num_envs=8", *TINY])
        == 0
    )
    resolved = yaml.safe_load((run / "config.yaml").read_text())
    assert resolved["num_envs"] == 8 and resolved["iterations"] == 1  # command line wins
    assert (
        resolved["env"]["reward_curriculum"]["initial"] == 0.6 and resolved["save_interval"] == 300
    )  # from the preset


def test_train_rejects_bad_input_clearly(capsys):
    assert cli.main(["train", "--task", "moonwalk"]) == 2
    assert "unknown task 'moonwalk'" in capsys.readouterr().err
    assert cli.main(["train", "ppo.learnig_rate=1"]) == 2
    assert "learning_rate" in capsys.readouterr().err


def test_a_run_directory_is_resumed_not_restarted(tmp_path, capsys):
    run = tmp_path / "run"
    assert cli.main(["train", "--iterations", "1", "--run-dir", str(run), *TINY]) == 0
    assert cli.main(["train", "--iterations", "2", "--run-dir", str(run), *TINY]) == 2
    assert f"already holds a run with checkpoints: continue it with --resume {run}" in capsys.readouterr().err
    assert cli.main(["train", "--resume", str(run), "--num-envs", "8", "--seed", "3"]) == 2
    assert "--num-envs, --seed cannot change on --resume" in capsys.readouterr().err


def test_the_written_config_is_the_one_that_runs(tmp_path):
    import yaml

    run = tmp_path / "run"
    # TINY's num_envs=8 comes after --num-envs: the override wins, and the env section follows
    assert cli.main(["train", "--iterations", "1", "--num-envs", "4", "--seed", "5", "--run-dir", str(run), *TINY]) == 0
    written = yaml.safe_load((run / "config.yaml").read_text())
    assert (written["num_envs"], written["env"]["num_envs"], written["env"]["seed"]) == (8, 8, 5)
    assert cli.main(["train", "--resume", str(run), "--iterations", "2", "ppo.entropy_coef=0.02"]) == 0
    written = yaml.safe_load((run / "config.yaml").read_text())
    assert written["iterations"] == 2 and written["ppo"]["entropy_coef"] == 0.02


def test_a_run_stopped_before_its_first_checkpoint_starts_again_on_resume(tmp_path, capsys):
    run = tmp_path / "run"
    assert cli.main(["train", "--iterations", "1", "--run-dir", str(run), *TINY]) == 0
    for path in [run / "latest.pt", *run.glob("model_*.pt")]:
        path.unlink()
    assert cli.main(["train", "--resume", str(run)]) == 0
    assert "has no checkpoint yet: starting the run again" in capsys.readouterr().out
    assert (run / "latest.pt").is_file()


@pytest.mark.parametrize(
    "argv, message",
    [
        (["bench", "train", "--num-envs", "0"], "argument --num-envs: must be at least 1, got 0"),
        (["bench", "train", "--iterations", "0"], "argument --iterations: must be at least 1, got 0"),
        (["bench", "native", "--threads", "-1"], "argument --threads: must be at least 0, got -1"),
        (["sweep", "--algos", "ppo", "--seeds", "0", "--jobs", "-2"], "argument --jobs: must be at least 0, got -2"),
        (["train", "--seed", "-1"], "argument --seed: must be at least 0, got -1"),
        (["analyze", "RUN", "--num-envs", "x"], "argument --num-envs: must be an integer, got 'x'"),
    ],
)
def test_counts_on_the_command_line_are_checked(argv, message, capsys):
    with pytest.raises(SystemExit) as e:
        cli.main(argv)
    assert e.value.code == 2 and message in capsys.readouterr().err


def test_settings_may_come_between_options(monkeypatch):
    """`eval RUN --episodes 1 env.episode_length_s=2` was refused as unrecognised
    (issue 19): key=value settings anywhere on the line reach the command, in order."""
    import skoop.eval.evaluate as evaluate_module

    seen = {}
    monkeypatch.setattr(evaluate_module, "evaluate", lambda run_dir, **kw: seen.update(kw) or {})
    monkeypatch.setattr(evaluate_module, "format_result", lambda result: "")
    assert cli.main(["eval", "RUN", "a.b=1", "--episodes", "1", "env.episode_length_s=2"]) == 0
    assert seen["overrides"] == ["a.b=1", "env.episode_length_s=2"] and seen["episodes"] == 1


def test_an_unknown_option_between_settings_is_still_refused(capsys):
    with pytest.raises(SystemExit) as e:
        cli.main(["eval", "RUN", "--episodes", "1", "--bogus", "env.x=2"])
    assert e.value.code == 2 and "unrecognized arguments: --bogus" in capsys.readouterr().err


@pytest.mark.parametrize(
    "text, match",
    [("a: [1", "is not valid YAML"), ("- 1\n", "found a value of type list"), ("3\n", "found a value of type int")],
)
def test_a_bad_config_preset_is_a_one_line_error(tmp_path, capsys, text, match):
    preset = tmp_path / "preset.yaml"
    preset.write_text(text)
    assert cli.main(["train", "--config", str(preset), "--run-dir", str(tmp_path / "run")]) == 2
    err = capsys.readouterr().err
    assert f"--config {preset}" in err and match in err and "Traceback" not in err
