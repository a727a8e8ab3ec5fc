"""Reward terms against hand-worked geometry (they are pure functions of the task's state)."""

import math
from types import SimpleNamespace

import numpy as np
import pytest

from skoop.envs import rewards


def feet_task(foot_pos, first_foot_pos, episode_step, ground=0.0):
    foot_pos = np.array([foot_pos], dtype=float)
    return SimpleNamespace(
        front_ids=np.array([0, 1]),
        rear_ids=np.array([2, 3]),  # FL, FR, RL, RR
        foot_pos=foot_pos,
        first_foot_pos=np.array([first_foot_pos], dtype=float),
        foot_height=foot_pos[..., 2] - ground,  # flat ground at height `ground`, as LeggedTask._refresh has it
        episode_step=np.array([episode_step]),
        cfg=SimpleNamespace(allow_contact_steps=30),
    )


@pytest.mark.parametrize("ground", [0.0, 0.1])
def test_foot_shift_averages_the_rear_distance_and_the_front_drift(ground):
    first = [[0.2, 0.1, 0.02], [0.2, -0.1, 0.02], [-0.3, 0.1, 0.05], [-0.3, -0.1, 0.05]]
    now = [
        [0.17, 0.14, 0.03],  # FL: 3 cm back, 4 cm aside -> 5 cm
        [0.30, -0.10, 0.10],  # FR: forward and up only -> 0
        [-0.3, 0.1, 0.02 + ground],  # RL: on its target, 2 cm above the ground -> 0
        [-0.27, -0.1, 0.06 + ground],  # RR: 3 cm forward, 4 cm too high -> 5 cm
    ]
    assert rewards.foot_shift(feet_task(now, first, 5, ground)) == pytest.approx([0.025 + 0.025])
    assert rewards.foot_shift(feet_task(now, first, 29, ground)) == pytest.approx([0.05])
    assert rewards.foot_shift(feet_task(now, first, 30, ground)) == pytest.approx([0.0])


def test_rear_air_counts_a_touch_of_at_least_1_newton():
    forces = {"RL_foot": 0.5, "RR_foot": 0.5, "RL_calf": 0.0, "RR_calf": 3.0}  # feet barely touching
    t = SimpleNamespace(
        rear_legs=("RL", "RR"), contact=lambda names, threshold: np.array([[forces[n] > threshold for n in names]])
    )
    assert rewards.rear_air(t) == pytest.approx([1 + 1])  # both feet airborne, and RR's calf down without its foot


def test_tilt_rate_counts_tilting_near_upright_and_not_turning():
    """On the rear legs (body x along world z), a spin about body x is a turn of the heading
    (free), one about body z tips the robot over (its square counts); lying down, nothing counts."""
    half = -math.pi / 4  # pitch -90 deg: body x to world z, body z to world -x
    up = [math.cos(half), 0.0, math.sin(half), 0.0]

    def task(quat, body_x, ang_vel):
        return SimpleNamespace(
            base_quat=np.array([quat]),
            base_ang_vel=np.array([ang_vel], dtype=float),
            body_x=np.array([body_x], dtype=float),
            heading=np.zeros(1),
        )

    assert rewards.tilt_rate(task(up, [0, 0, 1], [2.0, 0.0, 0.0]), 0.0, 0.7) == pytest.approx([0.0], abs=1e-12)
    assert rewards.tilt_rate(task(up, [0, 0, 1], [0.0, 0.0, 2.0]), 0.0, 0.7) == pytest.approx([4.0])
    assert rewards.tilt_rate(task(up, [0, 0, 1], [0.0, 3.0, 0.0]), 0.0, 0.7) == pytest.approx([9.0])
    lying = [1.0, 0.0, 0.0, 0.0]  # body x horizontal: cos 0 with [0, 0, 1], outside the gate
    assert rewards.tilt_rate(task(lying, [1, 0, 0], [0.0, 3.0, 0.0]), 0.0, 0.7) == pytest.approx([0.0])


def test_com_over_feet_pays_for_the_centre_of_mass_above_the_rear_feet_near_upright():
    def task(com, body_x):
        return SimpleNamespace(
            robot_com=lambda: np.array([com], dtype=float),
            foot_pos=np.array([[[0.3, 0.1, 0.0], [0.3, -0.1, 0.0], [0.0, 0.1, 0.02], [0.0, -0.1, 0.0]]]),
            rear_ids=np.array([2, 3]),
            body_x=np.array([body_x], dtype=float),
            heading=np.zeros(1),
        )

    up = [0, 0, 1]
    # above the rear feet's midpoint (height does not count), 5 cm off (one width), 10 cm off
    assert rewards.com_over_feet(task([0.0, 0.0, 0.4], up), 0.0, 0.05, 0.7) == pytest.approx([1.0])
    assert rewards.com_over_feet(task([0.03, 0.04, 0.4], up), 0.0, 0.05, 0.7) == pytest.approx([math.exp(-1)])
    assert rewards.com_over_feet(task([-0.1, 0.0, 0.4], up), 0.0, 0.05, 0.7) == pytest.approx([math.exp(-4)])
    # lying on four legs (body x horizontal) nothing counts
    assert rewards.com_over_feet(task([0.0, 0.0, 0.1], [1, 0, 0]), 0.0, 0.05, 0.7) == pytest.approx([0.0])
