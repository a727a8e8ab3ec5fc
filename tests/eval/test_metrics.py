"""The paper's metrics against values worked out by hand."""

import math

import numpy as np
import pytest

from skoop.envs.tasks.push_door import door_success
from skoop.eval import metrics


def test_symmetry_index():
    # 2 |0.8 - 0.6| / 1.4 x 100
    assert metrics.symmetry_index(0.8, 0.6) == pytest.approx(200 * 0.2 / 1.4)
    assert metrics.symmetry_index(0.5, 0.5) == 0.0
    assert metrics.symmetry_index(1.0, 0.0) == 200.0  # the largest possible asymmetry
    assert math.isnan(metrics.symmetry_index(0.0, 0.0))  # 0/0: nothing succeeded
    with pytest.raises(ValueError, match="lie in"):
        metrics.symmetry_index(1.2, 0.5)


def test_door_success_rule():
    third, near_open = math.pi / 3, math.pi / 2 - 0.1
    travel = np.array([2.5, 2.5, 1.0, 0.0, 2.5, 0.0, 2.0])
    hinge = np.array(
        [third + 0.01, third - 0.01, third + 0.01, near_open + 0.01, third + 0.01, near_open + 0.01, third + 0.05]
    )
    length = np.array([200, 200, 200, 151, 150, 150, 200])
    # travel and hinge / hinge too small / travel too small / wide open / too short / too short / travel not > 2
    expected = [True, False, False, True, False, False, False]
    assert door_success(travel, hinge, length).tolist() == expected


def test_phase_mae_and_amplitudes():
    left = np.array([0.0, 1.0, 2.0, 3.0])
    right = np.array([5.0, 5.0, 1.0, 2.0])
    # lag 2 pairs (0, 1) and (1, 2): |0 - 1| and |1 - 2|
    assert metrics.phase_mae(left, right, 2) == 1.0
    g = metrics.gait_metrics(left, right, 2)
    assert g["delta_theta"] == 3.5  # ranges 3 and 4
    assert g["delta_theta_diff"] == 1.0
    with pytest.raises(ValueError, match="lag"):
        metrics.phase_mae(left, right, 4)
    with pytest.raises(ValueError, match="equal length"):
        metrics.phase_mae(left, right[:3], 1)


def test_phase_mae_is_zero_for_legs_half_a_period_apart():
    dt, f = 0.02, 2.5
    lag = metrics.half_period_steps(f, dt)
    assert lag == 10  # TASKS.md: tau = 1 / (2 f dt)
    k = np.arange(400)
    left = np.sin(2 * np.pi * f * k * dt)
    right = np.sin(2 * np.pi * f * (k - lag) * dt)  # the right leg repeats the left one half a period later
    assert metrics.phase_mae(left, right, lag) < 1e-12
    # in phase, the right leg is the left one's negative half a period later: mean 2 |sin| over whole periods
    in_phase = metrics.phase_mae(left, left, lag)
    assert in_phase == pytest.approx(np.mean(2 * np.abs(left[:-lag])))


def test_cost_of_transport():
    # 10 W for 2 s over 2 m with 10 kg: 20 J / (10 kg 9.81 m/s^2 2 m)
    cot = metrics.cost_of_transport(
        np.array([10.0, 10.0]), np.array([2.0, 2.0]), np.array([10.0, 10.0]), np.array([2.0, 0.0])
    )
    assert cot[0] == pytest.approx(20.0 / (10.0 * 9.81 * 2.0))
    assert math.isnan(cot[1])  # no forward progress: undefined


def test_mean_std_formatting():
    assert metrics.mean_std([1.0, 3.0, float("nan")]) == (2.0, 1.0)
    assert metrics.format_mean_std([1.0, 3.0]) == "2 ± 1"
    assert metrics.format_mean_std([0.5]) == "0.5"
    assert metrics.format_mean_std([float("nan")]) == "n/a"
    assert metrics.format_mean_std([float("inf"), float("inf")]) == "∞"
    assert metrics.format_mean_std([float("inf"), 1.0, 3.0]) == "∞ in 1/3, else 2 ± 1"
    assert metrics.format_mean_std([float("inf"), float("nan")]) == "∞ in 1/2"
    assert metrics.format_mean_std([1.0, 3.0, float("nan")]) == "2 ± 1 (2/3)"  # a seed without a value shows
