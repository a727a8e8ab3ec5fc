"""The trained runs kept in results/cpu still behave as recorded, and the
shipped reports are what `skoop report` writes from the shipped runs.

scripts/ship-run evaluates each run as it copies it (eval/eval.json, 64
episodes a side). Here each run, copied elsewhere (nothing in it may depend
on where it lies), is evaluated again on a few episodes: its mean episode
length and return must agree with the record within sampling noise. A change
that breaks the envs, the networks, the observation layout or checkpoint
loading fails here.
"""

from __future__ import annotations

import json
import math
import shutil
from pathlib import Path

import pytest

from skoop.eval.evaluate import evaluate

REPO = Path(__file__).resolve().parents[1]
ROOT = REPO / "results" / "cpu" / "runs"
SWEEPS = REPO / "results" / "cpu" / "sweeps"
# the runs with a model: the recipe issue's, and the sweeps' headline seeds
RUNS = sorted(p.parent for p in ROOT.glob("*/*/seed*/latest.pt"))
RUNS += sorted(p.parent for p in SWEEPS.glob("*/*/seed*/latest.pt"))
TASKS = ("stand-dance", "walk-slope", "push-door")
EPISODES = 16  # per check: a few seconds of CPU for short episodes, under a minute for full ones
SIGMAS = 4.0  # the allowance on a difference of two sample means, in standard errors


def test_skoop_is_shipped_for_every_task():
    shipped = {(r.parts[-3], r.parts[-2]) for r in RUNS}
    missing = [t for t in TASKS if (t, "skoop") not in shipped]
    assert not missing, f"no shipped skoop run with a recorded eval for {missing} under {ROOT}"


@pytest.mark.parametrize("run_dir", RUNS, ids=[str(r.relative_to(REPO / "results" / "cpu")) for r in RUNS])
def test_a_shipped_run_still_behaves_as_recorded(run_dir, tmp_path):
    copy = tmp_path / "run"
    shutil.copytree(run_dir, copy, ignore=shutil.ignore_patterns("eval"))
    recorded = json.loads((run_dir / "eval" / "eval.json").read_text())["sides"]["right"]
    got = evaluate(copy, side="right", episodes=EPISODES, num_envs=EPISODES, seed=1, progress=None)["sides"]["right"]
    for name in ("length_s", "return"):
        mean, std = recorded[f"mean_{name}"], recorded[f"std_{name}"]
        # the two means' standard error, plus 2 % for episodes that all end alike (std 0)
        allowance = SIGMAS * std * math.sqrt(1 / EPISODES + 1 / recorded["episodes"]) + 0.02 * abs(mean)
        assert abs(got[f"mean_{name}"] - mean) <= allowance, (
            f"{'/'.join(run_dir.parts[-3:])}: mean {name} {got[f'mean_{name}']:.3f} over {EPISODES} episodes, "
            f"recorded {mean:.3f} +- {std:.3f} over {recorded['episodes']} (allowed difference {allowance:.3f})"
        )


# each shipped report, the runs it is written from and whether it has the paper's columns
REPORTS = [
    (REPO / "results" / "cpu", SWEEPS, True),
    (REPO / "results" / "cpu" / "walk-flat", ROOT / "walk-flat", False),
]


@pytest.mark.parametrize("out, runs, paper", REPORTS, ids=["paper tasks' sweeps", "walk-flat runs"])
def test_a_shipped_report_is_what_skoop_report_writes_from_its_runs(out, runs, paper, tmp_path, monkeypatch):
    from skoop.eval.report import report

    monkeypatch.chdir(REPO)  # the report names runs by the paths it was given
    written = report([runs.relative_to(REPO)], tmp_path, paper=paper).read_text()
    command = f"skoop report {runs.relative_to(REPO)} --out {out.relative_to(REPO)}" + (" --paper" if paper else "")
    assert written == (out / "report.md").read_text(), f"{out.relative_to(REPO)}/report.md is out of date: {command}"
