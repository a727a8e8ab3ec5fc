"""What every quadruped task shares: control with actuation lag, domain
randomisation, the observation history built from a declared layout,
commands, the reward pipeline with its curriculum, terminations and resets.

A task (one file in ``tasks/``) declares its scene, its observation terms,
its privileged terms, its reward terms with weights, and its terminations;
everything else happens here, vectorised over all envs. The settings are in
``envs/config.py``, the shared reward and termination terms in
``envs/rewards.py`` and ``envs/terminations.py``, the randomised physics in
``envs/randomization.py``, the mirror image of a whole env state (for the
symmetry check) in ``envs/mirroring.py``, the CPU training aids in
``envs/training_aids.py``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, fields
from typing import TYPE_CHECKING

import mujoco
import numpy as np

from skoop.envs import rewards as R
from skoop.envs import rotations as rot
from skoop.envs.config import LeggedConfig
from skoop.envs.randomization import PhysicalParameters, uniform_or_midpoint
from skoop.envs.sim import BatchedSim
from skoop.envs.training_aids import Assist, GravityRelief, restart_from_standing
from skoop.robots import RobotSpec
from skoop.symmetry import C2, Axial, Field, Invariant, Joints, Named, ObservationLayout, Polar, Rep

if TYPE_CHECKING:
    from skoop.envs.rewards import RewardTerm


@dataclass(frozen=True)
class ObsTerm:
    """One field of an observation and how to compute it from the task (raw,
    before the field's scale); noise is uniform +-noise after scaling."""

    field: Field
    compute: Callable[[LeggedTask], np.ndarray]
    noise: float = 0.0


class LeggedTask:
    """Base class of the tasks. Arrays are numpy, leading axis = env."""

    cfg: LeggedConfig
    #: whether a copy of one env's robot state is a valid state of another env
    #: (true on a shared plane without per-env objects; tasks say so)
    restarts_supported: bool = False

    def __init__(self, cfg: LeggedConfig, robot: RobotSpec):
        if not 0.0 <= cfg.restart_from_standing <= 1.0:
            raise ValueError(f"restart_from_standing is a share of resets in [0, 1], got {cfg.restart_from_standing}")
        if cfg.restart_from_standing > 0 and not self.restarts_supported:
            raise ValueError(f"{type(self).__name__} has per-env objects or terrain: restart_from_standing must be 0")
        if (cfg.assist.kp or cfg.assist.kd) and type(self).upright_direction is LeggedTask.upright_direction:
            raise ValueError(f"{type(self).__name__} declares no upright direction: assist.kp and assist.kd must be 0")
        if cfg.gait_prior.ramp_steps < 1:
            raise ValueError(f"gait_prior.ramp_steps must be at least 1, got {cfg.gait_prior.ramp_steps}")
        self.cfg, self.robot = cfg, robot
        self.rng = np.random.default_rng(cfg.seed)
        spec = robot.spec()
        add_rear_toes(spec, robot, cfg.rear_toe_length, cfg.rear_toe_width)
        self.build_scene(spec)
        self.model = spec.compile()
        cfg.physics.apply(self.model)
        if cfg.armature is not None:
            self.model.dof_armature[6 : 6 + robot.num_joints] = cfg.armature
        self.num_envs = cfg.num_envs
        self.sim = make_sim(cfg, self.model)
        self.dt = self.model.opt.timestep * cfg.control.decimation
        self.max_episode_length = int(round(cfg.episode_length_s / self.dt))
        self._index_model()
        self._declare()
        self._allocate()
        self._randomize_at_creation()
        self.reset(np.arange(self.num_envs))
        self.last_obs = self.observations(update_history=True)

    # ------------------------------------------------------------------ to override

    def build_scene(self, spec: mujoco.MjSpec) -> None:
        """Add terrain and task objects to the robot's spec (default: a floor plane)."""
        add_floor(spec)

    def frame_terms(self) -> tuple[ObsTerm, ...]:
        raise NotImplementedError

    def privileged_terms(self) -> tuple[ObsTerm, ...]:
        raise NotImplementedError

    def reward_terms(self) -> tuple[RewardTerm, ...]:
        """The task's reward terms, each with its weight from cfg.rewards."""
        raise NotImplementedError

    def shared_privileged_terms(self, contact_bodies: tuple[str, ...]) -> tuple[ObsTerm, ...]:
        """The critic's extras common to the tasks: base velocities, the
        randomised parameters mapped to [-1, 1], and contact flags."""
        dr = self.cfg.randomization
        return (
            ObsTerm(Field("base_lin_vel", Polar(), 2.0), lambda t: t.base_lin_vel),
            ObsTerm(Field("base_ang_vel", Axial(), 0.25), lambda t: t.base_ang_vel),
            ObsTerm(Field("friction", Invariant()), lambda t: t.normalized(t.physical.friction, dr.friction)),
            ObsTerm(Field("restitution", Invariant()), lambda t: t.normalized(t.physical.restitution, dr.restitution)),
            ObsTerm(
                Field("joint_friction", Joints(self.robot.symmetry, signed=False)),
                lambda t: t.normalized(t.physical.joint_friction, dr.joint_friction),
            ),
            ObsTerm(Field("com_offset", Polar()), lambda t: t.normalized(t.physical.com_offset, dr.com_offset_xz)),
            ObsTerm(Field("added_mass", Invariant()), lambda t: t.normalized(t.physical.added_mass, dr.added_mass)),
            ObsTerm(Field("contacts", Named(contact_bodies)), lambda t: t.contact(contact_bodies, 0.1)),
        )

    def randomize_task_parameters(self) -> None:
        """Draw per-env physical parameters of task objects (after the robot's)."""

    def apply_task_parameters(self) -> None:
        """Write them into the per-env model; derived constants follow after."""

    def step_metrics(self) -> dict[str, np.ndarray]:
        """Per-step quantities whose episode mean is an evaluation outcome.
        Here: the mechanical power sum |tau . qdot| (W), for the cost of transport."""
        return {"power": np.abs(self.torques * self.joint_vel).sum(axis=1)}

    def episode_outcomes(self, ids: np.ndarray) -> dict[str, np.ndarray]:
        """What evaluation records of each ending episode (envs `ids`, before
        their reset); tasks add their own (success, ...)."""
        steps = self.episode_step[ids]
        out = {
            "length": steps.astype(np.float64),
            "return": self.episode_reward[ids].copy(),
            "travel": self.base_pos[ids, 0] - self.start_pos[ids, 0],
            "mass": self.robot_mass[ids].copy(),
        }
        for name, sums in self.metric_sums.items():
            out[f"mean_{name}"] = sums[ids] / np.maximum(steps, 1)
        for name, fired in self.termination_last.items():  # why each episode ended (several may fire at once)
            out[f"ended_by_{name}"] = fired[ids].astype(np.float64)
        if "contact" in self.termination_last:  # and which banned bodies touched, where a contact ended it
            force = self.cfg.terminations.contact_force
            touching = self.contact(self.banned_bodies, force)[ids] & self.termination_last["contact"][ids, None]
            for j, body in enumerate(self.banned_bodies):
                out[f"ended_by_contact_{body}"] = touching[:, j].astype(np.float64)
        return out

    def initial_joint_pos(self) -> np.ndarray:
        """The joint positions an episode starts from (plus noise): sitting, for
        the tasks that get up from it."""
        return self.sit_q

    def initial_base_height(self) -> float:
        return self.start_height

    def reset_task(self, ids: np.ndarray) -> None:
        """Task state to draw at reset (commands, objects)."""

    def terrain_height(self, xy: np.ndarray) -> np.ndarray:
        """Terrain height under points (..., 2); flat ground by default."""
        return np.zeros(xy.shape[:-1])

    def mirror_task_state(self, src: np.ndarray, dst: np.ndarray) -> None:
        """Write into envs `dst` the sagittal mirror of the task state (and task
        parameters) of envs `src`; the parameters are applied afterwards."""

    # ------------------------------------------------------------------ set-up

    def _index_model(self) -> None:
        r, m = self.robot, self.model
        self.nj = r.num_joints
        self.default_q = r.pose(r.default_pose)
        self.sit_q = r.pose(r.sit_pose)
        lo, hi = m.jnt_range[1 : 1 + self.nj].T
        self.q_limits = (lo, hi)
        mid, half = (lo + hi) / 2, (hi - lo) / 2
        self.q_soft_limits = (mid - 0.95 * half, mid + 0.95 * half)
        self.feet = [f"{leg}_foot" for leg in r.legs]
        # rear (R*) and front (F*) legs by name, and their indices into robot.legs
        self.rear_legs, self.front_legs = r.rear_legs, r.front_legs
        self.rear_ids = np.array([r.legs.index(leg) for leg in self.rear_legs], dtype=np.int64)
        self.front_ids = np.array([r.legs.index(leg) for leg in self.front_legs], dtype=np.int64)
        self.leg_of_joint = np.repeat(np.arange(len(r.legs)), len(r.joint_kinds))
        # the gait prior's joints: each rear leg's thigh and calf, in rear_legs order
        self.rear_thigh_joints = np.array([r.joint_names.index(f"{leg}_thigh") for leg in self.rear_legs])
        self.rear_calf_joints = np.array([r.joint_names.index(f"{leg}_calf") for leg in self.rear_legs])
        self.contact_names = list(r.contact_bodies)
        self.contact_slices = [self.sim.sensor_slice(f"contact_{b}") for b in self.contact_names]
        self.foot_slices = {
            q: [self.sim.sensor_slice(f"{leg}_foot_{q}") for leg in r.legs] for q in ("pos", "linvel", "angvel")
        }
        self.base_id = m.body(r.base_body).id
        self.start_height = self._standing_height(self.initial_joint_pos())  # feet on flat ground
        # joint-space reflection for mirroring states and parameters
        perm, signs = r.symmetry.action("sagittal")
        self.joint_perm, self.joint_signs = np.asarray(perm), np.asarray(signs)
        self.leg_perm = np.array(Named(tuple(r.legs)).action("sagittal")[0])
        self.body_perm = np.array(Named(tuple(self.contact_names)).action("sagittal")[0])

    def _standing_height(self, q: np.ndarray) -> float:
        """Base height at which the lowest foot just touches flat ground (+2 mm)."""
        d = mujoco.MjData(self.model)
        d.qpos[:7] = [0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0]
        d.qpos[7 : 7 + self.nj] = q
        mujoco.mj_kinematics(self.model, d)
        lowest = min(d.xpos[self.model.body(f).id][2] for f in self.feet)
        return -lowest + self.robot.foot_radius + 0.002

    def _declare(self) -> None:
        self._frame_terms = self.frame_terms()
        self._privileged_terms = self.privileged_terms()
        self.frame_layout = ObservationLayout(tuple(t.field for t in self._frame_terms), "frame")
        self.policy_layout = self.frame_layout.history(self.cfg.history)
        self.privileged_layout = ObservationLayout(tuple(t.field for t in self._privileged_terms), "privileged")
        self._frame_rep = self.frame_layout.rep(C2)
        self._frame_scales = self.frame_layout.scales()
        self._frame_noise = np.concatenate([np.full(t.field.kind.dim, t.noise) for t in self._frame_terms])
        self._privileged_scales = self.privileged_layout.scales()
        declared = self.reward_terms()
        terms = {t.name: t for t in declared}
        # a guard on the declaration: one term per weight of cfg.rewards, labelled by its field
        settings = [f.name for f in fields(self.cfg.rewards)]
        repeated = sorted({t.name for t in declared if [d.name for d in declared].count(t.name) > 1})
        if repeated or set(terms) != set(settings):
            raise ValueError(
                f"{type(self).__name__}: reward settings {sorted(set(settings) - set(terms))} have no term,"
                f" terms {sorted(set(terms) - set(settings))} no setting, terms {repeated} repeated"
            )
        # summed in the settings' order, as before the terms were typed (same rounding)
        active = [terms[name] for name in settings if terms[name].weight != 0.0]
        self._rewards = {t.name: t.compute for t in active}
        self.reward_weights = {t.name: t.weight * self.dt for t in active}

    def representations(self, group=C2) -> dict[str, Rep]:
        """The representation of every observation group and of the actions."""
        return {
            "policy": self.policy_layout.rep(group),
            "privileged": self.privileged_layout.rep(group),
            "koopman": self._frame_rep if group is C2 else self.frame_layout.rep(group),
            "actions": self.robot.symmetry.rep(group),
        }

    def _allocate(self) -> None:
        n, nj = self.num_envs, self.nj
        self.actions = np.zeros((n, nj))
        self.last_actions = np.zeros((n, nj))
        self.older_actions = np.zeros((n, nj))  # a_{t-2}, for the swing-leg lag
        self.last_joint_vel = np.zeros((n, nj))
        self.prev_joint_pos = np.zeros((n, nj))
        self.episode_step = np.zeros(n, dtype=np.int64)
        self.restarted = np.zeros(n, dtype=bool)  # the episode continues a copied state
        self.assist = Assist(self.cfg.assist, self.cfg.eval_mode)
        self.gravity_relief = GravityRelief(self.cfg.gravity_relief, self.cfg.eval_mode)
        self.gait_index = np.zeros(n)
        self.first_foot_pos = np.zeros((n, len(self.feet), 3))
        self.history = np.zeros((n, self.cfg.history, self.frame_layout.dim))
        self.episode_sums = {k: np.zeros(n) for k in self.reward_weights}
        self.episode_reward = np.zeros(n)
        self.start_pos = np.zeros((n, 3))  # base position at the episode's start
        self.metric_sums: dict[str, np.ndarray] = {}  # filled by the first step
        #: the episodes that ended in the last step: {"ids": env ids, outcome name: values}
        self.finished: dict[str, np.ndarray] = {"ids": np.zeros(0, dtype=np.int64)}
        self.termination_last: dict[str, np.ndarray] = {}  # the termination terms of the last step
        self.common_step = 0
        self.curriculum_scale = self.cfg.reward_curriculum.initial if self._curriculum_on else 1.0
        #: sums a curriculum's statistics over every process that steps a slice of
        #: the run's envs (skoop.distributed.RankSum); alone, the envs are all here
        self.rank_sum: Callable[[np.ndarray], np.ndarray] = np.asarray
        self.kp_factor = np.ones((n, nj))
        self.kd_factor = np.ones((n, nj))
        self.push_interval = max(1, int(round(self.cfg.randomization.push_interval_s / self.dt)))

    @property
    def _curriculum_on(self) -> bool:
        return self.cfg.reward_curriculum.enabled and not self.cfg.eval_mode

    # ------------------------------------------------------------------ randomisation

    def draw_parameter(self, lo_hi: tuple[float, float], shape: tuple[int, ...] = ()) -> np.ndarray:
        """(num_envs, *shape) values uniform in lo_hi, or its midpoint with randomisation off."""
        return uniform_or_midpoint(self.rng, lo_hi, (self.num_envs,) + shape, self.cfg.randomization.enabled)

    def _randomize_at_creation(self) -> None:
        """Per-env physical parameters, fixed for the env's life (as the reference)."""
        self.physical = PhysicalParameters.draw(
            self.cfg, self.rng, self.model, self.contact_names, self.robot.base_body, self.nj
        )
        self.randomize_task_parameters()
        self._apply_physical_parameters()

    def _apply_physical_parameters(self) -> None:
        self.robot_mass = self.physical.apply(self.sim, self.contact_names, self.base_id, self.nj)
        self.apply_task_parameters()
        self.sim.set_const()
        self._gain, self._bias = self.sim.expand("actuator_gainprm"), self.sim.expand("actuator_biasprm")

    def _apply_gains(self, ids: np.ndarray) -> None:
        r = self.robot
        self._gain[ids, :, 0] = r.kp * self.kp_factor[ids]
        self._bias[ids, :, 1] = -r.kp * self.kp_factor[ids]
        self._bias[ids, :, 2] = -r.kd * self.kd_factor[ids]

    # ------------------------------------------------------------------ reset

    def reset(self, ids: np.ndarray) -> None:
        ids = np.asarray(ids, dtype=np.int64)
        if len(ids) == 0:
            return
        k = len(ids)
        dr = self.cfg.randomization
        if dr.enabled:
            self.kp_factor[ids] = self.rng.uniform(*dr.gain_factor, (k, self.nj))
            self.kd_factor[ids] = self.rng.uniform(*dr.gain_factor, (k, self.nj))
        self._apply_gains(ids)
        qpos = np.zeros((k, self.model.nq))
        qvel = np.zeros((k, self.model.nv))
        qpos[:, 2] = self.initial_base_height()
        qpos[:, 3:7] = self._initial_orientation(k)
        qpos[:, 7 : 7 + self.nj] = self.initial_joint_pos() + self.rng.uniform(-0.1, 0.1, (k, self.nj))
        qvel[:, 0:6] = self.rng.uniform(-0.1, 0.1, (k, 6))
        qvel[:, 6 : 6 + self.nj] = self.rng.uniform(-0.1, 0.1, (k, self.nj))
        self.place_robot(ids, qpos)
        self.sim.set_state(ids, qpos, qvel)
        self._refresh()
        # the reference fills its action history with the action that holds the current pose
        hold = (qpos[:, 7 : 7 + self.nj] - self.default_q) / self.robot.action_scale
        self.actions[ids] = self.last_actions[ids] = self.older_actions[ids] = hold
        self.last_joint_vel[ids] = qvel[:, 6 : 6 + self.nj]
        self.episode_step[ids] = 0
        self.restarted[ids] = False
        self.gait_index[ids] = 0.0
        self.history[ids] = 0.0
        for s in self.episode_sums.values():
            s[ids] = 0.0
        self.episode_reward[ids] = 0.0
        for s in self.metric_sums.values():
            s[ids] = 0.0
        self.start_pos[ids] = self.base_pos[ids]
        self.prev_joint_pos[ids] = self.joint_pos[ids]
        self.first_foot_pos[ids] = self.foot_pos[ids]
        self.reset_task(ids)

    def _initial_orientation(self, k: int) -> np.ndarray:
        deg = self.cfg.ood_orientation_deg
        if deg <= 0:
            return np.tile([1.0, 0.0, 0.0, 0.0], (k, 1))
        roll, pitch, yaw_ = np.radians(self.rng.uniform(-deg, deg, (3, k)))
        return rot.from_euler(roll, pitch, yaw_)

    def place_robot(self, ids: np.ndarray, qpos: np.ndarray) -> None:
        """Move the reset robots (qpos rows for `ids`) to their env origin."""

    # ------------------------------------------------------------------ state

    def _refresh(self) -> None:
        q, v, sd = self.sim.qpos, self.sim.qvel, self.sim.sensordata
        nj = self.nj
        self.base_pos = q[:, 0:3].copy()
        self.base_quat = q[:, 3:7].copy()
        self.base_lin_vel_world = v[:, 0:3].copy()
        self.base_ang_vel = v[:, 3:6].copy()  # MuJoCo's free joint: body frame
        self.base_lin_vel = rot.rotate_inverse(self.base_quat, self.base_lin_vel_world)
        n = self.num_envs
        self.projected_gravity = rot.rotate_inverse(self.base_quat, np.tile([0.0, 0.0, -1.0], (n, 1)))
        self.projected_forward = rot.rotate_inverse(self.base_quat, np.tile([1.0, 0.0, 0.0], (n, 1)))
        self.body_x = rot.rotate(self.base_quat, np.tile([1.0, 0.0, 0.0], (n, 1)))
        self.heading = np.arctan2(self.body_x[:, 1], self.body_x[:, 0])
        self.joint_pos = q[:, 7 : 7 + nj].copy()
        self.joint_vel = v[:, 6 : 6 + nj].copy()
        self.foot_pos = np.stack([sd[:, s] for s in self.foot_slices["pos"]], axis=1)
        self.foot_vel = np.stack([sd[:, s] for s in self.foot_slices["linvel"]], axis=1)
        self.foot_angvel = np.stack([sd[:, s] for s in self.foot_slices["angvel"]], axis=1)
        self.foot_height = self.foot_pos[..., 2] - self.terrain_height(self.foot_pos[..., :2])
        self.contact_force = np.stack([np.linalg.norm(sd[:, s][:, 1:4], axis=1) for s in self.contact_slices], axis=1)
        self.torques = self.sim.actuator_force.copy()

    def contact(self, names: tuple[str, ...], threshold: float) -> np.ndarray:
        """(N, len(names)) bool: which of the named bodies touch with more than `threshold` N."""
        idx = [self.contact_names.index(b) for b in names]
        return self.contact_force[:, idx] > threshold

    def rear_terrain_height(self) -> np.ndarray:
        return self.terrain_height(self.foot_pos[:, self.rear_ids, :2]).mean(axis=1)

    def robot_com(self) -> np.ndarray:
        """(N, 3) the robot's centre of mass (world), with each env's masses, at
        the instant the sensors describe (the feet's positions)."""
        bodies = np.flatnonzero(self.model.body_rootid == self.base_id)
        mass = self.sim.expand("body_mass")[:, bodies]
        return np.einsum("nb,nbk->nk", mass, self.sim.xipos[:, bodies]) / mass.sum(axis=1, keepdims=True)

    # ------------------------------------------------------------------ step

    def step(self, actions: np.ndarray) -> tuple[dict[str, np.ndarray], np.ndarray, np.ndarray, np.ndarray, dict]:
        actions = np.asarray(actions, dtype=np.float64)
        if actions.shape != (self.num_envs, self.nj):
            raise ValueError(f"actions must have shape ({self.num_envs}, {self.nj}), got {actions.shape}")
        if not np.all(np.isfinite(actions)):
            bad = np.argwhere(~np.isfinite(actions))[0]
            raise ValueError(f"actions contain NaN or infinity (env {bad[0]}, joint {self.robot.joint_names[bad[1]]})")
        c = self.cfg.control
        self.older_actions[:] = self.last_actions
        self.last_actions[:] = self.actions
        self.actions[:] = np.clip(actions, -c.action_clip, c.action_clip)
        self.last_joint_vel[:] = self.joint_vel
        self.prev_joint_pos[:] = self.joint_pos
        self.assist.apply(self)
        self.gravity_relief.apply(self)
        self.sim.step(self._control_sequence())
        self.episode_step += 1
        self.common_step += 1
        self.gait_index = (self.gait_index + self.dt * self.gait_frequency) % 1.0
        self._refresh()
        first = self.episode_step == 1
        self.first_foot_pos[first] = self.foot_pos[first]  # foot_shift's reference: after the first step
        self.pre_reward_update()
        for name, value in self.step_metrics().items():
            self.metric_sums.setdefault(name, np.zeros(self.num_envs))[:] += value
        rewards = self._compute_rewards()
        time_outs = self.episode_step >= self.max_episode_length
        terminated = self._terminations()
        self.termination_last["time_out"] = time_outs
        dones = terminated | time_outs
        log = self._handle_resets(np.flatnonzero(dones))
        self._push()
        self.last_obs = self.observations(update_history=True)
        return self.last_obs, rewards, dones, time_outs, log

    gait_frequency = 2.5  # Hz

    def upright_direction(self) -> np.ndarray:
        """(N, 3) world direction the trunk's x axis should point along when the
        robot stands on its rear legs; tasks that stand declare it (LeggedConfig.assist)."""
        raise NotImplementedError

    def pre_reward_update(self) -> None:
        """Per-step task bookkeeping before rewards (commands, object state)."""

    def _control_sequence(self) -> np.ndarray:
        """Position targets per sub-step with the actuation lag: at sub-step j of
        this policy step a leg with lag L sees the action of policy step
        floor((j - L) / decimation) relative to now (0, -1 or -2)."""
        c, r = self.cfg.control, self.robot
        swing_height = r.foot_radius if c.swing_height is None else c.swing_height
        swing = self.foot_height > swing_height  # (N, legs) at the start of the step
        lag = np.where(swing, c.swing_lag_substeps, c.stance_lag_substeps)[:, self.leg_of_joint]  # (N, nj)
        history = np.stack([self.actions, self.last_actions, self.older_actions])  # now, -1, -2
        seq = np.empty((self.num_envs, c.decimation, self.nj))
        for j in range(c.decimation):
            back = np.clip(-np.floor((j - lag) / c.decimation).astype(int), 0, 2)
            seq[:, j] = np.take_along_axis(history, back[None], axis=0)[0]
        targets = self.default_q + r.action_scale * seq
        if self.cfg.gait_prior.on:
            targets += self.gait_prior()[:, None, :]
        return targets

    def rear_swing_profile(self) -> np.ndarray:
        """(N, rear legs) how far each rear foot should be lifted now, in [0, 1]:
        the profile of the task's feet_clearance (the reference's triangle over
        the swing half of each foot's cycle; tasks with another one override)."""
        return R.swing_profile(self)

    def gait_prior(self) -> np.ndarray:
        """(N, nj) the gait prior's offsets to the position targets (LeggedConfig.gait_prior)."""
        g = self.cfg.gait_prior
        offsets = np.zeros((self.num_envs, self.nj))
        if not g.on:
            return offsets
        ramp = np.clip((self.episode_step - self.cfg.allow_contact_steps) / g.ramp_steps, 0.0, 1.0)
        lift = self.rear_swing_profile() * ramp[:, None]
        offsets[:, self.rear_thigh_joints] = g.thigh * lift
        offsets[:, self.rear_calf_joints] = g.calf * lift
        return offsets

    def _compute_rewards(self) -> np.ndarray:
        total = np.zeros(self.num_envs)
        self.reward_terms_last = {}  # weighted terms of this step, before clipping
        for name, weight in self.reward_weights.items():
            w = weight * self.curriculum_scale if weight < 0 else weight
            term = self._rewards[name]() * w
            self.reward_terms_last[name] = term
            total += term
            self.episode_sums[name] += term
        total = np.clip(total, 0.0, None)  # only positive rewards, as the reference
        self.episode_reward += total
        return total

    def _terminations(self) -> np.ndarray:
        """Whether each env's episode ends by a termination term (not the time-out);
        which terms fired is kept in `termination_last` for the log and evaluation."""
        self.termination_last = self.termination_terms()
        return np.logical_or.reduce(list(self.termination_last.values()))

    @property
    def banned_bodies(self) -> tuple[str, ...]:
        """The bodies whose contact ends an episode, where a task's "contact"
        term watches any (evaluation records which one touched)."""
        return ()

    def termination_terms(self) -> dict[str, np.ndarray]:
        """Named termination conditions, each (num_envs,) bool: the task file
        declares them (terms in envs/terminations.py, thresholds in
        cfg.terminations); the time-out is added apart."""
        raise NotImplementedError(f"{type(self).__name__} declares no termination terms")

    def _handle_resets(self, ids: np.ndarray) -> dict:
        log: dict[str, float | np.ndarray] = {}
        self.finished = {"ids": ids, **self.episode_outcomes(ids)}
        if len(ids):
            steps = np.maximum(self.episode_step[ids], 1)
            for name, sums in self.episode_sums.items():
                log[f"episode/reward_{name}"] = float(np.mean(sums[ids] / steps / self.dt))
            episode_reward = float(np.mean(self.episode_reward[ids]))
            log["episode/reward_per_step"] = float(np.mean(self.episode_reward[ids] / steps))
            log["episode/reward"] = episode_reward
            log["episode/length"] = float(np.mean(self.episode_step[ids]))
            for key, fired in self.finished.items():
                if key.startswith("ended_by_"):
                    # one flag per ended episode: the logger's mean over the iteration is the
                    # share of its ended episodes each term ended (Isaac Lab's Episode_Termination)
                    log[f"termination/{key.removeprefix('ended_by_')}"] = fired
            if self.cfg.restart_from_standing > 0:
                fresh = ~self.restarted[ids]
                if fresh.any():
                    # the task's own measure: episodes that began lying down, as evaluation's do
                    log["episode/length_normal_start"] = float(np.mean(self.episode_step[ids][fresh]))
        # the curricula decide from the envs of every rank, so on every rank at
        # the same steps, whether or not any of its own envs reset
        self.update_curricula(ids, log)
        rc = self.cfg.reward_curriculum
        if self._curriculum_on and self.common_step % rc.every_steps == 0:
            mean_reward = self.mean_over_ranks(self.episode_reward[ids])
            if mean_reward is not None and mean_reward > rc.threshold:
                self.curriculum_scale = min(1.0, self.curriculum_scale + rc.step)
        if len(ids):
            log["curriculum/negative_reward_scale"] = self.curriculum_scale
            if self.assist.on:
                log["curriculum/assist_scale"] = self.assist.scale
            if self.gravity_relief.on:
                log["curriculum/gravity_factor"] = self.gravity_relief.factor
        for aid in (self.assist, self.gravity_relief):
            if aid.on:
                aid.adapt(self, ids)
        self.reset(ids)
        restart_from_standing(self, ids)
        return log

    def update_curricula(self, ids: np.ndarray, log: dict) -> None:
        """Task curricula, given the envs about to reset (before their sums are
        cleared). Called at every step, `ids` possibly empty: a decision over all
        envs sums its statistics with `rank_sum` on every rank at the same steps."""

    def mean_over_ranks(self, values: np.ndarray) -> float | None:
        """The mean of per-env `values` of every rank's envs (None when no rank has any)."""
        total, count = self.rank_sum(np.array([np.sum(values), len(values)]))
        return float(total / count) if count > 0 else None

    #: the entries of training_state() that hold one value per env (gathered
    #: from the ranks into a checkpoint, sliced again on resume)
    per_env_state: tuple[str, ...] = ()

    def _push(self) -> None:
        """Every push interval, a random change of the base's horizontal velocity
        (the override's size in evaluation, none there by default)."""
        if self.cfg.push_velocity is not None:
            v = self.cfg.push_velocity
        else:
            v = 0.0 if self.cfg.eval_mode else self.cfg.randomization.push_velocity
        if v <= 0 or self.common_step % self.push_interval:
            return
        self.sim.qvel[:, 0:2] += self.push_change(v)

    def push_change(self, v: float) -> np.ndarray:
        """(num_envs, 2) change of the base's v_xy at a push of size `v`."""
        return self.rng.uniform(-v, v, (self.num_envs, 2))

    # ------------------------------------------------------------------ observations

    def frame(self) -> np.ndarray:
        """The current observation frame (with noise, unless disabled or in evaluation)."""
        return self._evaluate(self._frame_terms, self._frame_scales, noise=True)

    def observations(self, update_history: bool = False) -> dict[str, np.ndarray]:
        """The observation groups; with `update_history` the current frame is
        appended to the history first (once per step)."""
        if update_history:
            self.history[:, :-1] = self.history[:, 1:]
            self.history[:, -1] = self.frame()
        policy = self.history.reshape(self.num_envs, -1)
        return {
            "policy": policy.astype(np.float32),
            "privileged": self._evaluate(self._privileged_terms, self._privileged_scales, noise=False).astype(
                np.float32
            ),
            "koopman": self.history[:, -1].astype(np.float32),
        }

    def _evaluate(self, terms: tuple[ObsTerm, ...], scales: np.ndarray, noise: bool) -> np.ndarray:
        x = (
            np.concatenate(
                [np.asarray(t.compute(self), dtype=np.float64).reshape(self.num_envs, -1) for t in terms], axis=1
            )
            * scales
        )
        if noise and self.cfg.randomization.observation_noise and not self.cfg.eval_mode:
            amp = self._frame_noise
            x = x + self.rng.uniform(-1.0, 1.0, x.shape) * amp
        return x

    def normalized(self, value: np.ndarray, lo_hi: tuple[float, float]) -> np.ndarray:
        """A randomised parameter mapped from its range to [-1, 1]."""
        lo, hi = lo_hi
        return 2.0 * (value - lo) / (hi - lo) - 1.0 if hi > lo else np.zeros_like(value)

    # ------------------------------------------------------------------ checkpoints

    def training_state(self) -> dict:
        """What training has changed in the task (curricula, counters); episodes
        themselves restart on resume."""
        return {
            "common_step": self.common_step,
            "curriculum_scale": self.curriculum_scale,
            "assist_scale": self.assist.scale,
            "gravity_relief_scale": self.gravity_relief.scale,
        }

    def load_training_state(self, state: dict) -> None:
        self.common_step = int(state["common_step"])
        self.curriculum_scale = float(state["curriculum_scale"])
        # absent from checkpoints written before these aids existed
        self.assist.scale = float(state.get("assist_scale", self.assist.scale))
        self.gravity_relief.scale = float(state.get("gravity_relief_scale", self.gravity_relief.scale))


def make_sim(cfg: LeggedConfig, model: mujoco.MjModel) -> BatchedSim:
    """The batched simulation of cfg.engine."""
    if cfg.engine == "mujoco":
        return BatchedSim(model, cfg.num_envs, cfg.sim_threads)
    if cfg.engine == "bullet":
        if cfg.armature is not None or any(v is not None for v in vars(cfg.physics).values()):
            raise ValueError("env.armature and env.physics.* are MuJoCo settings: the bullet engine has none of them")
        from skoop.envs.bullet import BulletSim

        return BulletSim(model, cfg.num_envs, cfg.sim_threads)  # type: ignore[return-value]  # BatchedSim's interface
    raise ValueError(f"unknown env.engine {cfg.engine!r}: mujoco or bullet")


def add_rear_toes(spec: mujoco.MjSpec, robot: RobotSpec, length: float, width: float = 0.0) -> None:
    """Make each rear foot's collision sphere a capsule of the same radius from
    the foot's centre `length` m along the foot body's x axis (LeggedConfig.
    rear_toe_length; 0 keeps the spheres), or, with a `width`, add beside the
    sphere a flat box that wide over the same span, as thick as the sphere.
    The geoms keep the foot's class and contact parameters and add no mass
    (the body's inertial is explicit): only the shape of the contact changes,
    and the contact sensors, per body, count the toe. A toe rather than a sole centred
    on the foot: in the four-legged start the foot's x axis points up, and a
    heel would reach into the ground."""
    if length < 0 or width < 0:
        raise ValueError(f"rear_toe_length and rear_toe_width must be >= 0 (m), got {length} and {width}")
    if width > 0 and length == 0:
        raise ValueError("rear_toe_width needs a rear_toe_length")
    if length == 0:
        return
    for leg in robot.rear_legs:
        geom = spec.geom(f"{leg}_foot")
        if geom is None or geom.type != mujoco.mjtGeom.mjGEOM_SPHERE:
            raise ValueError(f"robot {robot.name!r}: rear_toe_length needs a sphere geom named {leg}_foot")
        if width == 0:
            geom.type = mujoco.mjtGeom.mjGEOM_CAPSULE
            geom.fromto = [0.0, 0.0, 0.0, length, 0.0, 0.0]
            continue
        r = robot.foot_radius
        sole = spec.body(f"{leg}_foot").add_geom(default=geom.classname)
        sole.name = f"{leg}_sole"
        sole.type = mujoco.mjtGeom.mjGEOM_BOX
        sole.pos = [length / 2, 0.0, 0.0]
        sole.size = [length / 2, width / 2, r]


def add_floor(spec: mujoco.MjSpec, friction: float = 1.0) -> None:
    """A ground plane that collides with the robot only (contype 1, conaffinity 2),
    with a checker texture so that motion shows in rendered videos."""
    spec.add_texture(
        name="floor_checker",
        type=mujoco.mjtTexture.mjTEXTURE_2D,
        builtin=mujoco.mjtBuiltin.mjBUILTIN_CHECKER,
        rgb1=[0.25, 0.3, 0.35],
        rgb2=[0.15, 0.18, 0.22],
        width=256,
        height=256,
        mark=mujoco.mjtMark.mjMARK_EDGE,
        markrgb=[0.6, 0.6, 0.6],
    )
    material = spec.add_material(name="floor", texrepeat=[2, 2], texuniform=True, reflectance=0.1)
    material.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = "floor_checker"
    spec.worldbody.add_geom(
        name="floor",
        type=mujoco.mjtGeom.mjGEOM_PLANE,
        size=[0, 0, 0.05],
        contype=1,
        conaffinity=2,
        friction=[friction, 0.005, 0.0001],
        material="floor",
    )
    spec.worldbody.add_light(pos=[0, 0, 3], dir=[0, 0, -1], type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL)
