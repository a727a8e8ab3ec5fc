"""scripts/stance-lqr on the shipped stand-dance run: a linear law holds the
static stance on nominal physics only with a feedback on trunk pitch that hardly
depends on how much effort it may spend, thousands of times the policy's own,
and not under PPO-sized action noise; under the randomisation only a law that
knows each env's physics holds it, and not through the training's pushes
(docs/bipedal-tasks.md)."""

import re

from tests.processes import SHIPPED_PPO_RUN as RUN
from tests.processes import run_script


def stance_lqr(*args):
    return run_script("stance-lqr", *args)


def test_holding_the_stance_takes_a_high_fixed_gain_and_little_noise():
    out = stance_lqr(RUN, "--envs", "4", "--effort", "1", "1000", "--noise", "1.0")
    assert out.returncode == 0, out.stderr
    gains = [float(g) for g in re.findall(r"feedback on trunk pitch ([+-][\d.]+) \(rear thigh\)", out.stdout)]
    own = re.search(r"the policy's own at step 45: ([+-][\d.]+) \(rear thigh\)", out.stdout)
    held = [int(n) for n in re.findall(r"held the full episode in (\d+)/4", out.stdout)]
    assert len(gains) == 2 and own and len(held) == 5, out.stdout
    assert min(abs(g) for g in gains) > 20.0, out.stdout  # tens of radians of target per radian of pitch
    assert abs(gains[1] - gains[0]) < 0.15 * abs(gains[0]), out.stdout  # 1000x the effort weight: about the same
    assert abs(float(own.group(1))) < min(abs(g) for g in gains) / 100, out.stdout
    nominal, randomised, own_law, pushed, noisy = held
    assert nominal == 4 and noisy == 0, out.stdout
    # these 4 draws (seed 0): the nominal law holds none of them, each env's own law holds them
    # all, and a push of 0.2 m/s (the first at 5 s) ends every one of them
    assert randomised == 0 and own_law == 4 and pushed == 0, out.stdout


def test_bad_arguments_are_refused_by_name():
    out = stance_lqr(RUN, "--envs", "0")
    assert out.returncode != 0 and "--step and --envs must be at least 1" in out.stderr
    out = stance_lqr(RUN, "--effort", "0")
    assert out.returncode != 0 and "--effort must be positive" in out.stderr
    out = stance_lqr(RUN, "--step", "400")
    assert out.returncode != 0 and "the episode ended at step" in out.stderr
