"""The Cyberdog 2 model: the published figures are in it (tests/robots/test_robots.py
checks what every robot must satisfy, its stance among them)."""

import mujoco
import numpy as np
import pytest

from skoop.robots import CYBERDOG2, get_robot

from .scene import model


def test_published_figures():
    m = model(CYBERDOG2)
    assert sum(m.body_mass) == pytest.approx(8.76, abs=0.01)  # 4.03 + 4 x (0.354 + 0.482 + 0.116 + 0.06 + 3 x 0.0567)
    names = [m.joint(i).name for i in range(1, m.njnt)]
    assert names == list(CYBERDOG2.joint_names)
    assert [m.actuator(i).name for i in range(m.nu)] == names
    np.testing.assert_allclose(m.body("FL_hip").pos, [0.164, 0.042, 0])
    np.testing.assert_allclose(m.body("RR_thigh").pos, [0, -0.094, 0])
    np.testing.assert_allclose(m.body("FR_calf").pos, [0, 0, -0.12])
    np.testing.assert_allclose(m.body("RL_foot").pos, [-0.0055, 0, -0.17391])
    assert m.geom("FL_foot").size[0] == 0.019
    np.testing.assert_allclose(m.jnt_range[m.joint("FL_thigh").id], [-2.7925, 1.3265])
    np.testing.assert_allclose(m.jnt_range[m.joint("RR_thigh").id], [-3.1416, 0.9774])
    np.testing.assert_allclose(m.jnt_range[m.joint("RL_calf").id], [0.5236, 2.5307])
    np.testing.assert_allclose(m.jnt_range[m.joint("FR_hip").id], [-0.6807, 0.6807])
    assert np.all(m.dof_armature[6:] == 0.005)
    assert np.all(m.actuator_gainprm[:, 0] == 30) and np.all(m.actuator_biasprm[:, 2] == -3)
    np.testing.assert_allclose(m.actuator_forcerange, np.tile([-12, 12], (12, 1)))


def test_unknown_robot_and_broken_models():
    with pytest.raises(KeyError, match="cyberdog2"):
        get_robot("spot")
    broken = mujoco.MjSpec.from_string(
        '<mujoco><worldbody><body name="base"><freejoint/><geom size="0.1"/></body></worldbody></mujoco>'
    ).compile()
    with pytest.raises(ValueError, match="leg joints"):
        CYBERDOG2.check(broken)


def test_body_groups_name_the_spec_s_bodies():
    r = CYBERDOG2
    assert r.bodies("base", "thigh") == ("base", "FL_thigh", "FR_thigh", "RL_thigh", "RR_thigh")
    assert r.bodies("front foot", "rear calf") == ("FL_foot", "FR_foot", "RL_calf", "RR_calf")
    assert set(r.bodies("base", "hip", "thigh", "calf", "foot")) == set(r.contact_bodies)
    for bad in ("thighs", "middle foot", "front left foot", ""):
        with pytest.raises(ValueError, match="no body group"):
            r.bodies(bad)
