"""The paper's evaluation metrics as plain functions of recorded numbers
(TASKS.md "Push door", "Gait metrics"); the task that produces the numbers
owns its success rule (``skoop.envs.tasks.push_door.door_success``)."""

from __future__ import annotations

import math

import numpy as np

GRAVITY = 9.81


def symmetry_index(success_right: float, success_left: float) -> float:
    """SI = 2 |SR_R - SR_L| / (SR_R + SR_L) x 100 %, in [0, 200]; NaN when both
    rates are 0 (the formula is 0/0: nothing succeeded on either side)."""
    if not (0.0 <= success_right <= 1.0 and 0.0 <= success_left <= 1.0):
        raise ValueError(f"success rates must lie in [0, 1], got {success_right} and {success_left}")
    total = success_right + success_left
    return math.nan if total == 0 else 200.0 * abs(success_right - success_left) / total


def cost_of_transport(
    mean_power: np.ndarray, duration: np.ndarray, mass: np.ndarray, distance: np.ndarray
) -> np.ndarray:
    """Mechanical CoT = integral |tau . qdot| dt / (m g d) per episode; NaN
    where the robot did not move forward (d <= 0), where the ratio means nothing.
    The reference divided by a hard-coded 15 kg; we use each env's actual mass."""
    distance = np.asarray(distance, dtype=np.float64)
    work = np.asarray(mean_power) * np.asarray(duration)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(distance > 0, work / (np.asarray(mass) * GRAVITY * distance), np.nan)


def phase_mae(q_left: np.ndarray, q_right: np.ndarray, lag: int) -> float:
    """mean_k |q_L(k) - q_R(k + lag)| over the k where both exist: how far the
    right leg is from repeating the left leg half a gait period later."""
    q_left, q_right = np.asarray(q_left, dtype=np.float64), np.asarray(q_right, dtype=np.float64)
    if q_left.shape != q_right.shape or q_left.ndim != 1:
        raise ValueError(f"joint traces must be 1-D and of equal length, got {q_left.shape} and {q_right.shape}")
    if lag < 0 or lag >= len(q_left):
        raise ValueError(f"lag {lag} must lie in [0, {len(q_left)})")
    return float(np.mean(np.abs(q_left[: len(q_left) - lag] - q_right[lag:])))


def half_period_steps(frequency_hz: float, dt: float) -> int:
    """tau = 1 / (2 f dt), as an integer number of steps (10 for 2.5 Hz at 50 Hz)."""
    return int(round(1.0 / (2.0 * frequency_hz * dt)))


def gait_metrics(q_left: np.ndarray, q_right: np.ndarray, lag: int) -> dict[str, float]:
    """Phase MAE, delta theta (the range max - min averaged over the two legs)
    and delta theta_diff (|range_L - range_R|) of one joint's left/right traces."""
    amp_l = float(np.ptp(q_left))
    amp_r = float(np.ptp(q_right))
    return {
        "phase_mae": phase_mae(q_left, q_right, lag),
        "delta_theta": (amp_l + amp_r) / 2,
        "delta_theta_diff": abs(amp_l - amp_r),
    }


def mean_std(values) -> tuple[float, float]:
    """Mean and (population) standard deviation over the finite values; NaN, NaN if none."""
    v = np.asarray(list(values), dtype=np.float64)
    v = v[np.isfinite(v)]
    if v.size == 0:
        return math.nan, math.nan
    return float(v.mean()), float(v.std())


def format_mean_std(values, digits: int = 3) -> str:
    """ "m ± s" over the finite values ("m" for one value), "(k/n)" appended
    when only k of the n values are finite; "∞" if all are +inf, "∞ in k/n"
    before the finite ones' summary if some are, "n/a" if none is a number."""
    v = np.asarray(list(values), dtype=np.float64)
    infinite = int(np.sum(v == np.inf))
    if infinite and infinite == v.size:
        return "∞"
    if infinite:
        rest = v[np.isfinite(v)]
        return f"∞ in {infinite}/{v.size}" + (f", else {format_mean_std(rest, digits)}" if rest.size else "")
    finite = v[np.isfinite(v)]
    if finite.size == 0:
        return "n/a"
    text = (
        f"{finite.mean():.{digits}g}"
        if finite.size == 1
        else f"{finite.mean():.{digits}g} ± {finite.std():.{digits - 1}g}"
    )
    return text if finite.size == v.size else f"{text} ({finite.size}/{v.size})"
