"""scripts/stance-modes on the shipped stand-dance run: its standing robot has a
fast tipping mode that the actuators barely reach (docs/bipedal-tasks.md)."""

import re

from tests.processes import SHIPPED_PPO_RUN as RUN
from tests.processes import run_script


def stance_modes(*args):
    return run_script("stance-modes", *args)


def test_the_standing_robot_tips_about_its_lateral_axis_out_of_the_actuators_reach():
    out = stance_modes(RUN, "--modes", "2")
    assert out.returncode == 0, out.stderr
    modes = re.findall(r"growing at\s+([+-][\d.]+)/s .*moves (\S+)", out.stdout)
    reach = [max(map(float, re.findall(r" (\d\.\d+)", line))) for line in out.stdout.splitlines() if "|u^T B|" in line]
    assert len(modes) == 2 and len(reach) == 2, out.stdout
    (fast_rate, fast_dof), (next_rate, _) = [(float(r), d) for r, d in modes]
    # tipping forward or back, doubling in < 0.23 s: 4.4/s measured, as the open loop of scripts/stance-lqr
    # (4.45/s) on the env's physics; the compiled model's (ground friction 1, not 2) gave 8.1/s
    assert 3.0 < fast_rate < 6.0 and fast_dof == "w_y", out.stdout
    assert 0.0 < next_rate < fast_rate / 2, out.stdout
    assert reach[0] < reach[1] / 3, out.stdout  # the tipping mode: far less reachable than the next one (4x)


def test_bad_arguments_are_refused_by_name():
    out = stance_modes(RUN, "--step", "0")
    assert out.returncode != 0 and "--step and --modes must be at least 1" in out.stderr
    out = stance_modes(RUN, "--step", "400")
    assert out.returncode != 0 and "the episode ended at step" in out.stderr
