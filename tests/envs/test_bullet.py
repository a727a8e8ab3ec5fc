"""The second physics engine (envs/bullet.py): the robot it builds from the
MuJoCo model, its state and sensor conventions, and open-loop rollouts
against MuJoCo's. Runs where the `bullet` extra is installed (the `test`
extra includes it, so CI runs these)."""

import copy

import mujoco
import numpy as np
import pytest

pytest.importorskip("pybullet")

from skoop.envs import make_task, task_config  # noqa: E402
from skoop.envs.bullet import BulletSim, restitution_of  # noqa: E402
from skoop.envs.sim import BatchedSim  # noqa: E402


@pytest.fixture(scope="module")
def task():
    cfg = task_config("stand-dance")
    cfg.num_envs, cfg.sim_threads = 1, 1
    cfg.randomization.enabled = False
    return make_task("stand-dance", cfg)


def sims(model, gravity=True, armature=None):
    """MuJoCo's and Bullet's simulation of one copy of `model`."""
    m = copy.deepcopy(model)
    if not gravity:
        m.opt.gravity[:] = 0.0
    if armature is not None:
        m.dof_armature[6:] = armature
    return BatchedSim(m, 1, 1), BulletSim(m, 1)


def moving_state(task, height):
    """A tilted, spinning, translating robot with bent, moving joints."""
    m = task.model
    q, v = np.zeros((1, m.nq)), np.zeros((1, m.nv))
    q[0, :3] = [0.1, -0.2, height]
    quat = np.array([0.9, 0.1, 0.3, 0.2])
    q[0, 3:7] = quat / np.linalg.norm(quat)
    q[0, 7:] = task.default_q + np.linspace(-0.2, 0.2, task.nj)
    v[0, :6] = [0.3, -0.2, 0.5, 1.0, -2.0, 0.5]
    v[0, 6:] = np.linspace(1.0, -1.0, task.nj)
    return q, v


def test_the_bullet_robot_has_the_models_masses_and_inertias(task):
    m = task.model
    sim = BulletSim(m, 1)
    c, robot = sim.clients[0], sim.robots[0]
    for body, link in sim.link_of_body.items():
        info = c.getDynamicsInfo(robot, link)
        assert info[0] == pytest.approx(m.body_mass[body], rel=1e-12), m.body(body).name
        assert info[2] == pytest.approx(tuple(m.body_inertia[body]), rel=1e-9), m.body(body).name
        assert info[3] == pytest.approx(tuple(m.body_ipos[body]), abs=1e-12), m.body(body).name
    assert len(sim.joint_ids) == task.nj


def test_state_and_sensors_read_back_in_mujocos_conventions(task):
    mj, bt = sims(task.model)
    q, v = moving_state(task, 2.0)
    mj.set_state(np.arange(1), q, v)
    bt.set_state(np.arange(1), q, v)
    np.testing.assert_allclose(bt.qpos, q, atol=1e-6)  # Bullet keeps orientations to ~1e-7
    np.testing.assert_allclose(bt.qvel, v, atol=1e-6)
    # foot sites: world position, linear and angular velocity (after the contact sensors)
    frames = slice(task.sim.sensor_slice("FL_foot_pos").start, None)
    np.testing.assert_allclose(bt.sensordata[:, frames], mj.sensordata[:, frames], atol=1e-6)
    # the robot's bodies' centres of mass (the world body's is not the robot's)
    np.testing.assert_allclose(bt.xipos[:, 1:], mj.xipos[:, 1:], atol=1e-6)


def test_free_flight_follows_mujocos_continuous_time_dynamics(task):
    # no contacts, no gravity: the multibody and the PD law alone, 0.4 s of
    # sinusoidal targets that saturate some torques. The reference is MuJoCo
    # at 0.2 ms with explicit Euler (the continuous-time dynamics both engines
    # approximate) and its armature near Bullet's none. (MuJoCo's training
    # settings, implicitfast at 5 ms, damp a saturated joint with its Kd all the
    # same, as its derivative ignores the clamp: 0.3 rad apart on this rollout.)
    m = copy.deepcopy(task.model)
    m.opt.gravity[:] = 0.0
    m.dof_armature[6:] = 1e-6
    bt = BulletSim(m, 1)
    m.opt.timestep, m.opt.integrator = 2e-4, mujoco.mjtIntegrator.mjINT_EULER
    mj = BatchedSim(m, 1, 1)
    per_step = int(round(4 * task.model.opt.timestep / m.opt.timestep))
    q, v = moving_state(task, 2.0)
    for s in (mj, bt):
        s.set_state(np.arange(1), q, 0.2 * v)
    worst = 0.0
    for k in range(20):
        target = task.default_q + 0.25 * np.sin(0.2 * k + np.arange(task.nj))
        mj.step(np.tile(target, (1, per_step, 1)))
        bt.step(np.tile(target, (1, 4, 1)))
        worst = max(worst, np.abs(mj.qpos[0, 7:] - bt.qpos[0, 7:]).max())
        np.testing.assert_allclose(bt.qpos[0, 3:7], mj.qpos[0, 3:7], atol=2e-3)
    assert 0.0 < worst < 0.01, worst


def test_standing_on_the_plane_follows_mujoco(task):
    # 2 s on four feet with targets swaying by 0.1 rad: heights, joints and the
    # contact pattern agree to within what two contact models differ by
    mj, bt = sims(task.model)
    m = task.model
    q, v = np.zeros((1, m.nq)), np.zeros((1, m.nv))
    q[0, 2], q[0, 3], q[0, 7:] = 0.33, 1.0, task.default_q
    for s in (mj, bt):
        s.set_state(np.arange(1), q, v)
    found = [task.sim.sensor_slice(f"contact_{b}").start for b in task.contact_names]
    net = []
    for k in range(100):
        target = task.default_q + 0.1 * np.sin(2 * np.pi * 0.05 * k + np.arange(task.nj))
        for s in (mj, bt):
            s.step(np.tile(target, (1, 4, 1)))
        assert abs(bt.qpos[0, 2] - mj.qpos[0, 2]) < 0.015, k
        assert np.abs(bt.qpos[0, 7:] - mj.qpos[0, 7:]).max() < 0.15, k
        net.append(sum(bt.sensordata[0, f + 3] for f in found))  # vertical: world frame here
    np.testing.assert_array_equal(bt.sensordata[0, found], mj.sensordata[0, found])  # the four feet
    assert np.mean(net[50:]) == pytest.approx(m.body_mass.sum() * 9.81, rel=0.05), "the feet carry the weight"


def test_a_task_runs_on_bullet_with_the_same_interface(task):
    cfg = task_config("stand-dance")
    cfg.num_envs, cfg.engine = 2, "bullet"
    t = make_task("stand-dance", cfg)
    for _ in range(3):
        obs, rewards, dones, _, _ = t.step(np.zeros((2, t.nj)))
    assert {k: o.shape[1] for k, o in obs.items()} == {k: o.shape[1] for k, o in task.observations().items()}
    assert np.all(np.isfinite(obs["policy"])) and rewards.shape == (2,)
    assert np.all(t.sim.actuator_force != 0.0)
    # randomised parameters reach the Bullet bodies
    c = t.sim.clients[1]
    link = t.sim.link_of_body[t.base_id]
    assert c.getDynamicsInfo(t.sim.robots[1], link)[0] == pytest.approx(t.sim.expand("body_mass")[1, t.base_id])
    mu = c.getDynamicsInfo(t.sim.robots[1], link)[1]
    assert mu == pytest.approx(t.physical.friction[1])


def test_restitution_inverts_the_damping_ratio_randomisation_writes():
    e = np.array([0.0, 0.1, 0.25, 0.4])
    z = np.where(e == 0, 1.0, -np.log(np.maximum(e, 1e-300)) / np.sqrt(np.pi**2 + np.log(np.maximum(e, 1e-300)) ** 2))
    np.testing.assert_allclose(restitution_of(z), e, atol=1e-12)


@pytest.mark.parametrize("task_name", ["push-door", "walk-slope"])
def test_scenes_beyond_a_plane_are_refused(task_name):
    cfg = task_config(task_name)
    cfg.num_envs, cfg.engine = 1, "bullet"
    with pytest.raises(ValueError, match="robot on a plane only"):
        make_task(task_name, cfg)


def test_mujoco_only_settings_and_unknown_engines_are_refused():
    cfg = task_config("stand-dance")
    cfg.num_envs, cfg.engine, cfg.armature = 1, "bullet", 0.002
    with pytest.raises(ValueError, match="MuJoCo settings"):
        make_task("stand-dance", cfg)
    cfg.armature, cfg.engine = None, "physx"
    with pytest.raises(ValueError, match="unknown env.engine 'physx'"):
        make_task("stand-dance", cfg)


def test_fields_the_engine_does_not_model_are_named(task):
    sim = BulletSim(task.model, 1)
    with pytest.raises(ValueError, match="does not model per-env geom_size"):
        sim.expand("geom_size")
