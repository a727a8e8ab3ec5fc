"""scripts/rise-trace on the shipped stand-dance run: the policy's rise onto the
rear legs ends leaning forward with the centre of mass ahead of the rear feet and
moving on forward, a capture point beyond it, and the episode ends soon after
(docs/bipedal-tasks.md)."""

import re

from tests.processes import SHIPPED_PPO_RUN as RUN
from tests.processes import run_script

SUMMARY = (
    r"the rise ends at step ([\d.]+): pitch ([+-][\d.]+) deg from vertical, CoM ([+-][\d.]+) cm ahead of the rear "
    r"feet at ([+-][\d.]+) m/s, capture point ([+-][\d.]+) cm ahead"
)


def test_the_shipped_policy_ends_its_rise_falling_forward():
    out = run_script("rise-trace", RUN, "--envs", "4", "--trace")
    assert out.returncode == 0, out.stderr
    found = re.search(SUMMARY, out.stdout)
    length = re.search(r"episodes last ([\d.]+) steps", out.stdout)
    assert found and length, out.stdout
    step, pitch, com, velocity, capture = (float(x) for x in found.groups())
    assert 30 < step < 70 and 5 < pitch < 30, out.stdout  # up by about step 45, leaning forward
    assert com > 2 and velocity > 0.05 and capture > com + 1, out.stdout  # ahead of the feet and going on
    assert float(length.group(1)) < 150, out.stdout  # and down within a second or two
    assert len(re.findall(r"^step +\d+: pitch", out.stdout, re.M)) > 30, out.stdout  # --trace: env 0's steps


def test_gravity_reaches_the_physics():
    """The shipped policy, made for full gravity, at 0.3 g: thrown off the ground
    while rising, its episodes end far sooner (the lifted-rear-foot termination)."""
    lengths = []
    for gravity in ("1", "0.3"):
        out = run_script("rise-trace", RUN, "--envs", "2", "--gravity", gravity)
        assert out.returncode == 0, out.stderr
        lengths.append(float(re.search(r"episodes last ([\d.]+) steps", out.stdout).group(1)))
    assert "0.3 g" in out.stdout and lengths[1] < lengths[0] / 2, (lengths, out.stdout)


def test_bad_arguments_are_refused_by_name():
    for bad in (("--envs", "0"), ("--gravity", "0")):
        out = run_script("rise-trace", RUN, *bad)
        assert out.returncode != 0 and "--envs must be at least 1 and --gravity positive" in out.stderr
