"""The Unitree Go2 model: its published figures are in it and the tasks' heights
follow its size (tests/robots/test_robots.py checks its stance)."""

import numpy as np
import pytest

from skoop.robots import CYBERDOG2, GO2, get_robot
from skoop.robots import go2 as g2

from .scene import model


def test_published_figures():
    m = model(GO2)
    assert get_robot("go2") is GO2
    assert sum(m.body_mass) == pytest.approx(6.921 + 4 * (0.678 + 1.152 + 0.241352))
    assert [m.actuator(i).name for i in range(m.nu)] == list(GO2.joint_names)
    np.testing.assert_allclose(m.body("FL_hip").pos, [0.1934, 0.0465, 0])
    np.testing.assert_allclose(m.body("RR_thigh").pos, [0, -0.0955, 0])
    np.testing.assert_allclose(m.body("FR_calf").pos, [0, 0, -0.213])
    np.testing.assert_allclose(m.body("RL_foot").pos, [-0.002, 0, -0.213])
    np.testing.assert_allclose(m.body("base").ipos, [0.021112, 0, -0.005366])
    np.testing.assert_allclose(m.body("RL_hip").ipos, [0.0054, 0.00194, -0.000105])  # the rear hips: x mirrored
    assert m.geom("FL_foot").size[0] == 0.022
    np.testing.assert_allclose(m.jnt_range[m.joint("FL_thigh").id], [-1.5708, 3.4907])
    np.testing.assert_allclose(m.jnt_range[m.joint("RR_thigh").id], [-0.5236, 4.5379])
    np.testing.assert_allclose(m.jnt_range[m.joint("RL_calf").id], [-2.7227, -0.83776])
    np.testing.assert_allclose(m.jnt_range[m.joint("FR_hip").id], [-1.0472, 1.0472])
    np.testing.assert_array_equal(GO2.joint_torque_limits, [23.7, 23.7, 45.43] * 4)
    assert np.all(m.dof_armature[6:] == 0.01)
    # the source's tensor about the COM: principal moments of its trunk (its tiny Ixy, Iyz set to 0)
    moments = np.sort(np.linalg.eigvalsh(_tensor(g2.TRUNK_I)))
    np.testing.assert_allclose(moments, [0.0244531, 0.0980771, 0.107027], rtol=2e-4)
    thigh = np.sort(m.body_inertia[m.body("FL_thigh").id])
    np.testing.assert_allclose(thigh, [0.000878787, 0.00584149, 0.00594973], rtol=1e-4)


def _tensor(i):
    ixx, iyy, izz, ixy, ixz, iyz = i
    return np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])


def test_upright_heights_scale_with_the_rear_leg():
    k = g2.SIZE_VS_CYBERDOG2
    assert k == pytest.approx((0.1934 + 0.213 + np.hypot(0.002, 0.213)) / (0.164 + 0.12 + np.hypot(0.0055, 0.17391)))
    assert GO2.upright.lift_target == pytest.approx(k * CYBERDOG2.upright.lift_target)
    assert GO2.upright.walking == pytest.approx(k * 0.35)
    assert CYBERDOG2.upright.lift_low == 0.15 and CYBERDOG2.upright.stand_high == 0.35  # the paper's
