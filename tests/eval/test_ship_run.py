"""scripts/ship-run: the copy a run is kept as in results/, with and without its model."""

import gzip
import json
import shutil
import subprocess
import sys
from pathlib import Path

import yaml

from skoop.cli import main

SCRIPT = Path(__file__).resolve().parents[2] / "scripts" / "ship-run"


def ship(*args):
    return subprocess.run([sys.executable, str(SCRIPT), *map(str, args)], capture_output=True, text=True)


def test_a_run_without_its_model_keeps_its_results_naming_the_copy(runs, tmp_path):
    run = tmp_path / "trained"  # a copy without results, whatever other tests left in the shared run
    shutil.copytree(runs["walk-slope"], run, ignore=shutil.ignore_patterns("eval"))
    dst = tmp_path / "kept"
    refused = ship(run, dst, "--no-checkpoint")
    assert refused.returncode != 0 and "evaluate the run first" in refused.stderr
    assert main(["eval", str(run), "--episodes", "2", "--num-envs", "2"]) == 0
    log = tmp_path / "progress.txt"
    log.write_text("[it     1/2] return 0.1\n[it     2/2] return 0.2\n")
    done = ship(run, dst, "--no-checkpoint", "--every", "2", "--log", log)
    assert done.returncode == 0, done.stderr
    assert not list(dst.glob("*.pt")) and not (dst / "exported").exists()
    assert yaml.safe_load((dst / "config.yaml").read_text())["run_dir"] == str(dst)
    result = json.loads((dst / "eval" / "eval.json").read_text())
    assert result["run"] == str(dst), "the copied result names the copy, not the training directory"
    assert list(dst.glob("events.out.tfevents.*"))
    assert gzip.decompress((dst / "train.log.gz").read_bytes()) == log.read_bytes()
    again = ship(run, dst, "--no-checkpoint")
    assert again.returncode != 0 and "is not empty" in again.stderr
