"""`skoop eval` end to end on tiny runs."""

import json
import math

import numpy as np
import pytest

from skoop.cli import main
from skoop.eval import metrics
from skoop.eval.evaluate import GaitRecorder
from skoop.robots import get_robot


def read(run, name="eval"):
    return json.loads((run / "eval" / f"{name}.json").read_text())


def test_push_door_success_rate_and_symmetry_index(runs, capsys):
    run = runs["push-door"]
    assert main(["eval", str(run), "--episodes", "6", "--num-envs", "3"]) == 0
    assert "SR" in capsys.readouterr().out
    r = read(run)
    assert r["episodes_per_side"] == 6 and set(r["sides"]) == {"right", "left"}
    for side in r["sides"].values():
        assert side["episodes"] == 6
        assert 0.0 <= side["success_rate"] <= 1.0
        assert side["mean_length_s"] > 0
    sr, sl = r["sides"]["right"]["success_rate"], r["sides"]["left"]["success_rate"]
    if sr + sl == 0:
        assert r["symmetry_index"] is None  # NaN: undefined
    else:
        assert r["symmetry_index"] == pytest.approx(metrics.symmetry_index(sr, sl))


def test_ood_and_one_side(runs):
    run = runs["push-door"]
    assert main(["eval", str(run), "--episodes", "2", "--num-envs", "2", "--ood", "--side", "left"]) == 0
    r = read(run, "eval_ood")
    assert r["ood"] and list(r["sides"]) == ["left"] and "symmetry_index" not in r


def test_stand_dance_gait_metrics_come_from_the_recorded_traces(runs):
    run = runs["stand-dance"][0]
    # the untrained robot falls within a second: a window it survives
    assert main(["eval", str(run), "--episodes", "4", "--num-envs", "4", "--gait-window", "0,25"]) == 0
    r = read(run)
    for side in ("right", "left"):
        gait = r["sides"][side]["gait"]
        assert gait["lag_steps"] == 10
        saved = np.load(run / "eval" / f"gait_{side}.npz")
        complete = saved["complete"]
        assert gait["envs"] == len(complete) > 0
        joints = [str(j) for j in saved["joints"]]
        expected = np.mean([
            np.mean([metrics.phase_mae(saved["traces"][e, :25, joints.index(f"RL_{j}")], saved["traces"][e, :25, joints.index(f"RR_{j}")], 10) for e in complete])
            for j in ("thigh", "calf")
        ])
        assert gait["phase_mae"] == pytest.approx(expected)
        assert (run / "eval" / f"joint_angles_{side}.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        assert math.isfinite(r["sides"][side]["tracking_mse_w_z"])


def test_walk_slope_is_its_own_mirror(runs, capsys):
    run = runs["walk-slope"]
    assert main(["eval", str(run), "--episodes", "2", "--num-envs", "2"]) == 0
    assert "mirrored task is the task itself" in capsys.readouterr().out
    assert list(read(run)["sides"]) == ["right"]


def test_gait_recorder_keeps_only_first_episodes():
    rec = GaitRecorder.for_robot(get_robot("cyberdog2"), steps=3)

    class FakeTask:  # what the recorder reads of a task
        num_envs = 2
        joint_pos = np.zeros((2, 12))
        finished = {"ids": np.array([], dtype=np.int64)}

    t = FakeTask()
    for step in range(5):
        t.joint_pos = np.full((2, 12), float(step))
        t.finished = {"ids": np.array([1])} if step == 1 else {"ids": np.array([], dtype=np.int64)}
        rec(t, None, {})
    assert rec.complete().tolist() == [0]  # env 1's first episode ended after one step
    assert rec.traces[0, :, 0].tolist() == [0.0, 1.0, 2.0]
    assert rec.filled[1] == 1


def test_bad_arguments_are_clear_errors(runs, tmp_path, capsys):
    assert main(["eval", str(tmp_path)]) == 2
    assert "not a skoop run directory" in capsys.readouterr().err
    assert main(["eval", str(runs["stand-dance"][0]), "--episodes", "2", "--gait-window", "0,5"]) == 2
    assert "longer than the half-period lag" in capsys.readouterr().err
    assert main(["eval", str(runs["push-door"]), "--episodes", "0"]) == 2
