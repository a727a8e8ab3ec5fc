"""Diagonal inertias of simple solids, for robot and task models built from
published masses and sizes (MuJoCo's diaginertia)."""

from __future__ import annotations

from typing import overload

import numpy as np


@overload
def box_inertia(m: float, a: float, b: float, c: float) -> tuple[float, float, float]: ...
@overload
def box_inertia(m: np.ndarray, a: float, b: float, c: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]: ...


def box_inertia(m, a, b, c):
    """Uniform solid box of full sizes a, b, c: diagonal inertia at its centre (m may be per env)."""
    return (m * (b * b + c * c) / 12, m * (a * a + c * c) / 12, m * (a * a + b * b) / 12)


def cylinder_inertia(m: float, r: float, h: float, axis: int) -> tuple[float, ...]:
    """Uniform solid cylinder: m r^2 / 2 about its axis, m (3 r^2 + h^2) / 12 across."""
    along, across = m * r * r / 2, m * (3 * r * r + h * h) / 12
    return tuple(along if k == axis else across for k in range(3))


def point_inertia(m: float, d: tuple[float, float, float]) -> tuple[float, float, float]:
    """Parallel-axis term of a point mass at offset d on a body axis (so diagonal)."""
    x, y, z = d
    return (m * (y * y + z * z), m * (x * x + z * z), m * (x * x + y * y))


def add_inertia(*tensors: tuple[float, ...]) -> tuple[float, ...]:
    """Sum of diagonal inertias (about one point, on the same axes)."""
    return tuple(sum(c) for c in zip(*tensors, strict=True))
