"""The nn benchmark runs every case and compares against a plain MLP (sizes tiny here)."""

import torch

from skoop.bench import nn as bench_nn
from skoop.bench.common import stand_dance_reps


def test_plain_mlp_has_the_widths_asked_for():
    net = bench_nn.plain_mlp(10, 3, (8, 4))
    linears = [m for m in net if isinstance(m, torch.nn.Linear)]
    assert [(m.in_features, m.out_features) for m in linears] == [(10, 8), (8, 4), (4, 3)]


def test_stand_dance_reps_have_the_task_dimensions():
    obs, act = stand_dance_reps(3)
    assert (obs.dim, act.dim) == (141, 12)


def test_run_reports_training_and_rollout_for_actor_and_critic():
    results = bench_nn.run(bench_nn.Sizes(batch=16, hidden=(8, 4), repeats=1), progress=lambda _: None)
    assert len(results) == 5
    networks, elu = results[:4], results[4]
    assert all(r.baselines_s["plain MLP"] > 0 and r.time_s > 0 for r in networks)
    assert {r.subject for r in networks} == {"EMLP", "invariant MLP"}
    assert elu.subject == "skoop.nn.ELU" and elu.baselines_s["nn.ELU"] > 0 and "(16, 8)" in elu.case
    torch.set_num_threads(1)
