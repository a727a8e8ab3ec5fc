"""Vectorised rotations for MuJoCo's (w, x, y, z) quaternions, shape (..., 4)."""

from __future__ import annotations

import numpy as np


def rotate(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """R(q) v for unit quaternions q (..., 4) and vectors v (..., 3)."""
    w, u = q[..., :1], q[..., 1:]
    t = 2.0 * np.cross(u, v)
    return v + w * t + np.cross(u, t)


def rotate_inverse(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """R(q)^T v: a world vector in the body frame."""
    conj = q * np.array([1.0, -1.0, -1.0, -1.0])
    return rotate(conj, v)


def from_euler(roll: np.ndarray, pitch: np.ndarray, yaw_: np.ndarray) -> np.ndarray:
    """Quaternion of intrinsic z-y-x (yaw, pitch, roll) Euler angles."""
    cr, sr = np.cos(roll / 2), np.sin(roll / 2)
    cp, sp = np.cos(pitch / 2), np.sin(pitch / 2)
    cy, sy = np.cos(yaw_ / 2), np.sin(yaw_ / 2)
    return np.stack(
        [
            cr * cp * cy + sr * sp * sy,
            sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy,
        ],
        axis=-1,
    )


def wrap_to_pi(a: np.ndarray) -> np.ndarray:
    return (a + np.pi) % (2 * np.pi) - np.pi


def mirror_quat_sagittal(q: np.ndarray) -> np.ndarray:
    """The orientation reflected through the world x-z plane (y -> -y)."""
    return q * np.array([1.0, -1.0, 1.0, -1.0])
