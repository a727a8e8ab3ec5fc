"""`skoop eval` end to end on tiny runs."""

import json
import math

import numpy as np
import pytest

from skoop.cli import main
from skoop.eval import metrics
from skoop.eval.evaluate import GaitRecorder, summarize
from skoop.eval.run import eval_env_config, load_run, run_episodes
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


def test_the_symmetry_index_compares_the_right_and_left_success_rates(runs, monkeypatch):
    """With unequal rates per door (0.75 right, 0.25 left) SI = 2 |0.5| / 1.0 = 100 %."""
    from skoop.eval import evaluate as module

    real = module.summarize

    def summarize(task, outcomes):
        return real(task, outcomes) | {"success_rate": {"right": 0.75, "left": 0.25}[task.cfg.door.side]}

    monkeypatch.setattr(module, "summarize", summarize)
    r = module.evaluate(runs["push-door"], episodes=2, num_envs=2, progress=None)
    assert r["sides"]["right"]["success_rate"] == 0.75 and r["sides"]["left"]["success_rate"] == 0.25
    assert r["symmetry_index"] == pytest.approx(100.0)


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
        expected = np.mean(
            [
                np.mean(
                    [
                        metrics.phase_mae(
                            saved["traces"][e, :25, joints.index(f"RL_{j}")],
                            saved["traces"][e, :25, joints.index(f"RR_{j}")],
                            10,
                        )
                        for e in complete
                    ]
                )
                for j in ("thigh", "calf")
            ]
        )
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

    t = FakeTask()
    # env 0 runs one long episode; env 1 ends its first episode after 2 steps
    for k, steps in enumerate([[0, 0], [1, 1], [2, 0], [3, 1]]):
        t.episode_step = np.array(steps)
        t.joint_pos = np.full((2, 12), float(k))
        rec(t, None)
    assert rec.complete().tolist() == [0]
    assert rec.traces[0, :, 0].tolist() == [0.0, 1.0, 2.0]  # indexed by episode step
    assert rec.filled[1] == 2 and np.isnan(rec.traces[1, 2]).all()


def test_recorded_angles_are_the_states_each_step_starts_from(runs):
    """Against the task's own joint angles, and a window that ends exactly at
    an episode's last step (the reference's [600, 1000) with 1000-step episodes)."""
    run = load_run(runs["stand-dance"][0])
    cfg = eval_env_config(
        run.cfg, 3, 0, overrides=["env.episode_length_s=0.2", "env.allow_contact_steps=100"]
    )  # 10-step episodes
    rec = GaitRecorder.for_robot(get_robot("cyberdog2"), steps=10)
    seen = {}  # env 0's first episode: step -> joint angles

    def both(task, actions):
        step = int(task.episode_step[0])
        if step == 0 and seen:
            seen["done"] = True
        if "done" not in seen:
            seen[step] = task.joint_pos[0].copy()
        rec(task, actions)

    task, out = run_episodes(run, cfg, 2, both)
    env = out["env"].astype(int)
    assert np.bincount(env).tolist() == [2, 2, 2]  # every env ran its episodes
    first_lengths = [out["length"][env == e][0] for e in range(3)]
    assert rec.complete().tolist() == [e for e in range(3) if first_lengths[e] == 10]
    assert first_lengths[0] == 10, "env 0 should live to its time-out here"
    cols = list(rec.joint_index.values())
    for step in range(10):
        np.testing.assert_array_equal(rec.traces[0, step], seen[step][cols])


def test_summary_numbers_from_hand_made_outcomes():
    class Door:
        dt = 0.02

    outcomes = {
        "length": np.array([200.0, 100.0, 300.0, 400.0, 250.0]),
        "return": np.array([1.0, 2.0, 3.0, 4.0, 5.0]),
        "travel": np.array([2.5, 0.1, 1.0, 0.2, 3.0]),
        "mean_power": np.array([50.0, 10.0, 20.0, 5.0, 40.0]),
        "mass": np.full(5, 10.0),
        "success": np.array([1.0, 0.0, 0.0, 1.0, 1.0]),
        "time_to_open": np.array([3.0, np.nan, np.nan, 7.0, 4.0]),
        "door_angle": np.array([1.5, 0.2, 1.0, 1.5, 1.5]),
        "mean_v_xy_sq_error": np.array([0.1, 0.2, 0.3, 0.4, 0.5]),
        "mean_w_z_sq_error": np.array([1.0, 2.0, 3.0, 4.0, 5.0]),
    }
    r = summarize(Door(), outcomes)
    assert r["success_rate"] == 0.6 and r["success_rate_se"] == pytest.approx(np.sqrt(0.6 * 0.4 / 5))
    assert r["time_to_completion_s"] == pytest.approx(14 / 3)  # mean over the successful episodes: (3 + 7 + 4) / 3
    assert r["episode_length_success_s"] == pytest.approx((200 + 400 + 250) / 3 * 0.02)  # the reference's TTC
    # CoT of the episodes that travelled >= 0.5 m, mean power x duration / (m g travel)
    cot = {0: 50 * 4 / (10 * 9.81 * 2.5), 2: 20 * 6 / (10 * 9.81 * 1.0), 4: 40 * 5 / (10 * 9.81 * 3.0)}
    assert r["cost_of_transport"] == pytest.approx(np.mean(list(cot.values())))
    assert r["cost_of_transport_episodes"] == 3
    # successes only (episode 3 succeeded but barely moved)
    assert r["cost_of_transport_success"] == pytest.approx((cot[0] + cot[4]) / 2)
    assert r["cost_of_transport_success_episodes"] == 2
    assert r["mean_return"] == 3.0 and r["mean_length_s"] == pytest.approx(250 * 0.02)
    # population spreads, as the shipped-run check's noise allowance reads them
    assert r["std_return"] == pytest.approx(np.sqrt(2.0)) and r["std_length_s"] == pytest.approx(
        np.sqrt(10000.0) * 0.02
    )
    assert r["mean_door_angle"] == pytest.approx(1.14)
    # tracking errors are per step: each episode weighs by its length
    lengths = outcomes["length"]
    assert r["tracking_mse_v_xy"] == pytest.approx(np.dot(lengths, [0.1, 0.2, 0.3, 0.4, 0.5]) / lengths.sum())
    assert r["tracking_mse_w_z"] == pytest.approx(np.dot(lengths, [1.0, 2.0, 3.0, 4.0, 5.0]) / lengths.sum())


def test_json_output_is_valid(runs, capsys):
    assert main(["eval", str(runs["push-door"]), "--episodes", "2", "--num-envs", "2", "--json"]) == 0
    r = json.loads(capsys.readouterr().out)  # strict JSON (no NaN) and nothing else
    assert r["task"] == "push-door"


def test_bad_arguments_are_clear_errors(runs, tmp_path, capsys):
    assert main(["eval", str(tmp_path)]) == 2
    assert "not a skoop run directory" in capsys.readouterr().err
    assert main(["eval", str(runs["stand-dance"][0]), "--episodes", "2", "--gait-window", "0,5"]) == 2
    assert "longer than the half-period lag" in capsys.readouterr().err
    for flag in ("--episodes", "--num-envs"):
        with pytest.raises(SystemExit):  # a usage error
            main(["eval", str(runs["push-door"]), flag, "0"])
        assert f"argument {flag}: must be at least 1, got 0" in capsys.readouterr().err
    from skoop.eval.evaluate import evaluate

    with pytest.raises(ValueError, match="--num-envs must be at least 1"):  # the same from Python
        evaluate(runs["push-door"], num_envs=0)
