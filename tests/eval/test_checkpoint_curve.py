"""scripts/checkpoint-curve: each checkpoint of a run evaluated under fixed settings."""

import json
import subprocess
import sys
from pathlib import Path

from skoop.rl.config import apply_overrides, default_config
from skoop.rl.train import train

from ..rl.tiny import TINY

SCRIPT = Path(__file__).resolve().parents[2] / "scripts" / "checkpoint-curve"


def curve(*args):
    return subprocess.run([sys.executable, str(SCRIPT), *map(str, args)], capture_output=True, text=True)


def test_each_checkpoint_is_evaluated_once_and_a_rerun_resumes(tmp_path):
    run = tmp_path / "run"
    cfg = apply_overrides(default_config("walk-flat", "ppo"), TINY + ["iterations=5", "save_interval=2"])
    cfg.run_dir = str(run)
    assert train(cfg) == 0
    saved = sorted(int(p.stem.split("_")[1]) for p in run.glob("model_*.pt"))
    assert saved[0] == 0 and saved[-1] == 4, saved
    settings = ("env.commands.fixed=0.5,0,0", "--every", "4", "--episodes", "2")
    first = curve(run, *settings, "--until", "3")
    assert first.returncode == 0, first.stderr
    rows = json.loads((run / "eval" / "checkpoints.json").read_text())["checkpoints"]
    assert [r["iteration"] for r in rows] == [0, 2]  # multiples of 4, and the last one up to 3
    assert all(r["mean_length_s"] > 0 and "mean_travel_m" in r for r in rows)
    # the share of full-length (20 s) episodes, bounded by the mean length
    assert all(0 <= r["full_length"] <= 1 and r["mean_length_s"] >= 20 * r["full_length"] - 1e-9 for r in rows)
    assert first.stdout.count("full length") == 2
    (run / "model_0.pt").unlink()  # a rerun keeps what is done and adds the rest
    second = curve(run, *settings)
    assert second.returncode == 0, second.stderr
    again = json.loads((run / "eval" / "checkpoints.json").read_text())["checkpoints"]
    assert [r["iteration"] for r in again] == [0, 2, 4] and again[:2] == rows
    assert not list((run / "eval").glob("eval*.json")), "a checkpoint's eval must not stand as the run's"
    other = curve(run, "env.commands.fixed=0,0,0", "--every", "4", "--episodes", "2")
    assert other.returncode != 0 and "holds another evaluation" in other.stderr
    # the report plots them against iterations
    from skoop.cli import main

    out = tmp_path / "report"
    assert main(["report", str(run), "--out", str(out)]) == 0
    md = (out / "report.md").read_text()
    assert "1 run(s) evaluated checkpoint by checkpoint: 2 episodes" in md and "env.commands.fixed=0.5,0,0" in md
    for png in ("walk-flat_checkpoints_travel.png", "walk-flat_checkpoints_episode.png"):
        assert (out / png).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and f"]({png})" in md
