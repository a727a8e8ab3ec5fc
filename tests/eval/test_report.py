"""`skoop report` from tiny runs: tables with mean ± std over seeds, real PNGs."""

import json

import numpy as np

from skoop.cli import main
from skoop.eval.report import find_runs, read_scalars


def is_png(path):
    return path.is_file() and path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_report_from_two_seeds(runs, tmp_path, capsys):
    seeds = runs["stand-dance"]
    for run in seeds:  # results for the tables; eval of seed 1 is left out on purpose
        assert main(["analyze", str(run), "--episodes", "2", "--num-envs", "2"]) == 0
    assert main(["eval", str(seeds[0]), "--episodes", "2", "--num-envs", "2", "--gait-window", "0,25"]) == 0
    out = tmp_path / "report"
    assert main(["report", str(seeds[0].parent), "--out", str(out)]) == 0  # the directory above both seeds
    md = (out / "report.md").read_text()
    finals = [read_scalars(r)["Training/mean_reward"][1][-1] for r in seeds]
    row = next(line for line in md.splitlines() if line.startswith("| skoop | 0, 1 |"))
    assert f"{np.mean(finals):.3g} ± {np.std(finals):.2g}" in row
    assert "### Koopman model" in md and "### Gait" in md
    # the prediction table has a row per side, with mean ± std over the seeds
    h_step = [
        json.loads((r / "eval" / "analyze.json").read_text())["prediction"]["left"]["state_h_step"] for r in seeds
    ]
    row = next(line for line in md.splitlines() if line.startswith("| skoop | left |"))
    assert row.split("|")[5].strip() == f"{np.mean(h_step):.3g} ± {np.std(h_step):.2g}"
    assert f"`skoop eval {seeds[1]}`" in md  # named as missing, not invented
    pngs = ["stand-dance_eigenvalues.png", "stand-dance_skoop_joint_angles.png"]
    pngs += [f"stand-dance_{c}{x}.png" for c in ("reward", "length") for x in ("", "_time")]  # iterations, wall time
    for png in pngs:
        assert is_png(out / png), png
        assert f"]({png})" in md
    lengths = [read_scalars(r)["Training/mean_episode_length"][1][-1] for r in seeds]
    row = next(line for line in md.splitlines() if line.startswith("| skoop | 0, 1 |"))
    assert row.split("|")[5].strip() == f"{np.mean(lengths):.3g} ± {np.std(lengths):.2g}"
    assert "paper" not in md


def test_the_papers_numbers_beside_ours(runs, tmp_path):
    from skoop.eval import paper

    run = runs["stand-dance"][0]
    assert main(["analyze", str(run), "--episodes", "2", "--num-envs", "2"]) == 0
    assert main(["eval", str(run), "--episodes", "2", "--num-envs", "2", "--gait-window", "0,25"]) == 0
    out = tmp_path / "report"
    assert main(["report", str(run), "--out", str(out), "--paper"]) == 0
    lines = (out / "report.md").read_text().splitlines()
    gait = next(line for line in lines if line.startswith("| skoop |") and "paper" not in line and "/" in line)
    assert gait.rstrip(" |").endswith(" | ".join(paper.GAIT["skoop"]))
    koopman = [
        line for line in lines if line.startswith("| skoop |") and paper.KOOPMAN["stand-dance", "ecdae"][0] in line
    ]
    assert len(koopman) == 1 and koopman[0].rstrip(" |").endswith(" | ".join(paper.KOOPMAN["stand-dance", "ecdae"]))


def test_an_analysis_in_older_units_is_left_out_and_named(runs, tmp_path):
    run = runs["stand-dance"][0]
    assert main(["analyze", str(run), "--episodes", "2", "--num-envs", "2"]) == 0
    path = run / "eval" / "analyze.json"
    current = path.read_text()
    old = json.loads(current)
    del old["format"]  # as written before the errors were in the state's units
    path.write_text(json.dumps(old))
    try:
        out = tmp_path / "report"
        assert main(["report", str(run), "--out", str(out)]) == 0
        md = (out / "report.md").read_text()
    finally:
        path.write_text(current)
    assert "### Koopman model" not in md
    assert f"`skoop analyze {run}`" in md


def test_report_needs_runs(tmp_path, capsys):
    assert main(["report", str(tmp_path), "--out", str(tmp_path / "out")]) == 2
    assert "no run directory" in capsys.readouterr().err


def test_find_runs_dedups(runs):
    one = runs["stand-dance"][0]
    assert find_runs([one, one.parent]) == sorted({one, runs["stand-dance"][1]})


def write_events(path, name, iterations, seconds, wall0):
    """A training process's events file: per iteration its learning time, return and the
    return against whole seconds of learning, as rsl-rl-lib logs them."""
    from torch.utils.tensorboard import SummaryWriter

    tmp = path / f"writing-{name}"
    writer = SummaryWriter(str(tmp))
    for k, (it, sec) in enumerate(zip(iterations, seconds, strict=True)):
        wall = wall0 + k
        writer.add_scalar("Performance/learning_time", 0.5, it, walltime=wall)
        writer.add_scalar("Training/mean_reward", float(it), it, walltime=wall)
        writer.add_scalar("Training/mean_reward/time", float(it), sec, walltime=wall + 0.001)
    writer.close()
    (f,) = tmp.glob("events.out.tfevents.*")
    f.rename(path / f"events.out.tfevents.{name}.host.1.0")
    tmp.rmdir()


def test_a_resumed_runs_curves_go_on_from_its_checkpoint(tmp_path):
    """Iterations 0-9, then a resume from iteration 5's checkpoint: the later file's values
    replace the earlier's from iteration 6, and the learning time goes on from the resume,
    whether the resumed process counted it from 0 (runs before checkpoints kept it) or from
    the checkpoint's."""
    for restarted in (True, False):
        run = tmp_path / str(restarted)
        run.mkdir()
        write_events(run, "1000", range(10), range(1, 11), wall0=1000)  # 1 s an iteration
        later = range(1, 5) if restarted else range(7, 11)
        write_events(run, "2000", range(6, 10), later, wall0=2000)
        s = read_scalars(run)
        steps, values = s["Training/mean_reward"]
        assert list(steps) == list(range(10)) and list(values) == list(range(10))
        seconds, values = s["Training/mean_reward/time"]
        assert list(seconds) == list(range(1, 11)), restarted
        assert list(values) == list(range(10))


def test_runs_of_one_variant_with_other_settings_are_labelled_apart(tmp_path):
    from skoop.eval.report import RunRecord, label_runs

    def record(algo, seed, **settings):
        base = {"algo": algo, "seed": str(seed), "run_dir": f"r/{algo}/{seed}", "koopman.predict_action": "sampled"}
        return RunRecord(tmp_path, "walk-flat", algo, seed, settings={**base, **settings})

    records = [
        record("skoop", 0),
        record("skoop", 1, **{"koopman.predict_action": "mean"}),
        record("skoop", 2, **{"koopman.predict_action": "mean"}),
        record("skoop-nopred", 0),  # no predicted latent: the setting does not apply
        record("ppo", 0, **{"koopman.predict_action": "mean"}),  # no Koopman model at all
        record("ppo", 1),
    ]
    label_runs(records)
    assert [r.label for r in records] == [
        "skoop (koopman.predict_action=sampled)",
        "skoop (koopman.predict_action=mean)",
        "skoop (koopman.predict_action=mean)",
        "skoop-nopred",
        "ppo",
        "ppo",
    ]
    label_runs(records[:1] + records[3:])  # nothing that applies differs: the variants alone
    assert [r.label for r in records[:1] + records[3:]] == ["skoop", "skoop-nopred", "ppo", "ppo"]
