"""scripts/stance-modes on the shipped stand-dance run: its standing robot has a
fast tipping mode that the actuators barely reach (README "What was tried")."""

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
    assert fast_rate > 5.0 and fast_dof == "w_y", out.stdout  # tipping forward or back, doubling in < 0.14 s
    assert next_rate > 0.0
    assert reach[0] < reach[1] / 5, out.stdout  # the tipping mode: far less reachable than the next one


def test_bad_arguments_are_refused_by_name():
    out = stance_modes(RUN, "--step", "0")
    assert out.returncode != 0 and "--step and --modes must be at least 1" in out.stderr
    out = stance_modes(RUN, "--step", "400")
    assert out.returncode != 0 and "the episode ended at step" in out.stderr
