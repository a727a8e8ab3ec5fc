"""Push door: stand up on the rear legs and push open a hinged door ahead
(TASKS.md "Push door"). No velocity commands.

The door (0.9 x 0.05 x 2.8 m panel, hinge about z limited to [0, pi/2]) hangs
from a frame on a mocap body, so its side and placement are per-env state:
the right-opening door of training (hinge on the robot's left, +y) and its
exact y-mirror (``side="left"``, the mirrored task) are the same model, and
the symmetry check can pair one with the other.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Literal

import mujoco
import numpy as np

from skoop.envs import rewards as R
from skoop.envs import terminations as T
from skoop.envs.config import LeggedConfig, PenaltyWeights, RewardCurriculumConfig
from skoop.envs.legged import LeggedTask, ObsTerm, add_floor
from skoop.envs.mirroring import FLIP_Y
from skoop.robots.inertia import box_inertia
from skoop.symmetry import Custom, Field, Invariant, Joints, Named, Polar

PANEL = (0.9, 0.05, 2.8)  # m
HINGE_IN_FRAME = (0.025, 0.03, 0.0)  # hinge position in the frame
PANEL_IN_HINGE = (0.45, -0.025, 0.0)  # panel centre from the hinge
ROOT_HEIGHT = 1.42
POST = (0.05, 0.06, 2.84)  # frame posts, at the hinge and 0.97 m along
#: frame orientations (w, x, y, z): the right door spans -y from its hinge; the
#: left one is its mirror image (180 deg about (1, 1, 0)/sqrt 2, the box being symmetric)
FRAME_QUAT = {"right": (0.70710678, 0.0, 0.0, -0.70710678), "left": (0.0, 0.70710678, 0.70710678, 0.0)}


@dataclass
class PushDoorRewards(PenaltyWeights):
    only_move_forward: float = 3.0
    face_forward: float = -0.1
    not_too_upright: float = -0.4
    upright: float = 1.0
    lift_up_linear: float = 0.5


@dataclass
class DoorRewardShape:
    """The door task's own reward parameters (REFERENCE_NOTES 4.2)."""

    forward_velocity: float = 0.5  # m/s: only_move_forward's target world velocity, along x
    forward_width: float = 0.05  # (m/s)^2: its exp(-error^2 / width)
    too_upright_angle: float = 0.05  # rad: not_too_upright penalises the body x axis within this of vertical
    swing_height: float = 0.05  # m: feet_clearance lifts a rear foot this high over ...
    foot_clearance: float = 0.02  # m: ... this resting height


@dataclass
class DoorConfig:
    side: Literal["right", "left"] = "right"  # training uses the right-opening door only
    density: tuple[float, float] = (200.0, 250.0)  # kg/m^3
    hinge_friction: tuple[float, float] = (0.005, 0.02)
    hinge_damping: tuple[float, float] = (0.01, 0.05)
    initial_angle: tuple[float, float] = (0.0, 0.2)
    ahead: tuple[float, float] = (0.4, 0.6)  # hinge frame x from the robot's spawn point
    aside: float = 0.45  # and |y|, +- aside_spread
    aside_spread: float = 0.2
    feature_noise: float = 0.02  # on the door corner and normal given to the policy


@dataclass
class DoorTerminationConfig(T.TerminationConfig):
    front_foot_z: float = 0.02  # m: a front foot this low after move_after_steps (the robot dropped to four legs)


@dataclass
class PushDoorConfig(LeggedConfig):
    history: int = 5
    rewards: PushDoorRewards = field(default_factory=PushDoorRewards)
    reward_shape: DoorRewardShape = field(default_factory=DoorRewardShape)
    reward_curriculum: RewardCurriculumConfig = field(default_factory=lambda: RewardCurriculumConfig(initial=0.4))
    door: DoorConfig = field(default_factory=DoorConfig)
    upright_lean: float = 0.2
    move_after_steps: int = 80  # forward progress counts, and front feet may not touch, after this
    terminations: DoorTerminationConfig = field(default_factory=DoorTerminationConfig)
    backward_push: float = 0.2  # m/s: every push also slows v_x by up to this (REFERENCE_NOTES 4.2)

    def mirrored(self) -> PushDoorConfig:
        """The mirrored task: the door on the other side."""
        return replace(self, door=replace(self.door, side="left" if self.door.side == "right" else "right"))


# --- the door task's own reward terms (before their weights)


def only_move_forward(t: PushDoor) -> np.ndarray:
    """Walking at the target velocity along world x, on the rear legs (the base
    above the robot's upright.walking height), once it should move."""
    shape = t.cfg.reward_shape
    error = t.base_lin_vel_world - [shape.forward_velocity, 0.0, 0.0]
    tracking = np.exp(-np.sum(error**2, axis=1) / shape.forward_width)
    return tracking * (t.base_pos[:, 2] > t.robot.upright.walking) * (t.episode_step > t.cfg.move_after_steps)


def not_too_upright(t: PushDoor) -> np.ndarray:
    """The body x axis nearly vertical (the robot should lean into its walk)."""
    return np.arccos(np.clip(t.body_x[:, 2], -1.0, 1.0)) < t.cfg.reward_shape.too_upright_angle


def alternating_swing_profile(t: PushDoor) -> np.ndarray:
    """(N, rear legs) the door's swing profile: the rear feet lift by turns, RL on
    +sin 2 pi phi and RR on -sin (the positive part)."""
    s = np.sin(2 * np.pi * t.gait_index)
    turn = np.array([1.0 if leg == "RL" else -1.0 for leg in t.rear_legs])
    return np.clip(s[:, None] * turn, 0.0, None)


def alternating_feet_clearance(t: PushDoor) -> np.ndarray:
    """The door's feet_clearance: the rear feet follow alternating_swing_profile to
    swing_height over foot_clearance; after the first steps."""
    shape = t.cfg.reward_shape
    target = shape.swing_height * alternating_swing_profile(t) + shape.foot_clearance
    return np.sum((target - t.foot_height[:, t.rear_ids]) ** 2, axis=1) * (t.episode_step > t.cfg.allow_contact_steps)


def front_foot_down(t: PushDoor) -> np.ndarray:
    """A front foot down once the robot should walk on its rear legs."""
    low = (t.foot_pos[:, t.front_ids, 2] < t.cfg.terminations.front_foot_z).any(axis=1)
    return low & (t.episode_step > t.cfg.move_after_steps)


def door_opened(travel: np.ndarray, hinge_angle: np.ndarray) -> np.ndarray:
    """The door part of the success rule: (forward travel > 2 m and hinge > pi/3) or hinge > pi/2 - 0.1."""
    return ((travel > 2.0) & (hinge_angle > np.pi / 3)) | (hinge_angle > np.pi / 2 - 0.1)


def door_success(travel: np.ndarray, hinge_angle: np.ndarray, episode_length: np.ndarray) -> np.ndarray:
    """TASKS.md's success rule, evaluated at the episode's end: the door opened
    and the episode lasted more than 150 steps."""
    return door_opened(travel, hinge_angle) & (episode_length > 150)


class PushDoor(LeggedTask):
    cfg: PushDoorConfig

    # --- scene

    def build_scene(self, spec: mujoco.MjSpec) -> None:
        add_floor(spec)
        frame = spec.worldbody.add_body(name="door_frame", mocap=True, pos=[0.5, 0.45, ROOT_HEIGHT])
        for i, y in enumerate((0.0, 0.97)):
            frame.add_geom(
                name=f"door_post_{i}",
                type=mujoco.mjtGeom.mjGEOM_BOX,
                size=[p / 2 for p in POST],
                pos=[y, 0.0, 0.0],
                contype=1,
                conaffinity=2,
            )
        mass = 225.0 * PANEL[0] * PANEL[1] * PANEL[2]  # nominal; randomised per env at creation
        # explicit inertia: the robot's MJCF compiles with inertiafromgeom="false"
        panel = frame.add_body(
            name="door_panel",
            pos=list(HINGE_IN_FRAME),
            mass=mass,
            ipos=list(PANEL_IN_HINGE),
            inertia=list(box_inertia(mass, *PANEL)),
            explicitinertial=True,
        )
        panel.add_joint(name="door_hinge", type=mujoco.mjtJoint.mjJNT_HINGE, axis=[0, 0, 1], range=[0, np.pi / 2])
        panel.add_geom(
            name="door_panel",
            type=mujoco.mjtGeom.mjGEOM_BOX,
            size=[p / 2 for p in PANEL],
            pos=list(PANEL_IN_HINGE),
            contype=1,
            conaffinity=2,
            rgba=[0.6, 0.4, 0.25, 1],
        )

    def _index_model(self) -> None:
        super()._index_model()
        m = self.model
        self.panel_id = m.body("door_panel").id
        self.hinge_qpos = m.jnt_qposadr[m.joint("door_hinge").id]
        self.hinge_dof = m.jnt_dofadr[m.joint("door_hinge").id]

    def _allocate(self) -> None:
        super()._allocate()
        n = self.num_envs
        self.side_left = np.full(n, self.cfg.door.side == "left")
        self.door_root = np.zeros((n, 3))
        self.door_corner = np.zeros((n, 3))
        self.door_normal = np.zeros((n, 3))
        self.first_open_step = np.zeros(n, dtype=np.int64)  # 0: not yet

    def randomize_task_parameters(self) -> None:
        d = self.cfg.door
        self.door_density = self.draw_parameter(d.density)
        self.hinge_friction = self.draw_parameter(d.hinge_friction)
        self.hinge_damping = self.draw_parameter(d.hinge_damping)

    def apply_task_parameters(self) -> None:
        sim, (a, b, c) = self.sim, PANEL
        mass = self.door_density * a * b * c
        sim.expand("body_mass")[:, self.panel_id] = mass
        sim.expand("body_inertia")[:, self.panel_id] = np.stack(box_inertia(mass, a, b, c), axis=1)
        sim.expand("dof_frictionloss")[:, self.hinge_dof] = self.hinge_friction
        sim.expand("dof_damping")[:, self.hinge_dof] = self.hinge_damping

    # --- reset: door placement, hinge angle, the door features the policy gets

    def place_robot(self, ids: np.ndarray, qpos: np.ndarray) -> None:
        d, k = self.cfg.door, len(ids)
        sign = np.where(self.side_left[ids], -1.0, 1.0)  # the hinge sits at +y for the right door
        x = self.rng.uniform(*d.ahead, k)
        y = sign * (d.aside + self.rng.uniform(-d.aside_spread, d.aside_spread, k))
        self.door_root[ids] = np.column_stack([x, y, np.full(k, ROOT_HEIGHT)])
        theta = self.rng.uniform(*d.initial_angle, k)
        qpos[:, self.hinge_qpos] = theta
        self._place_door(ids)
        noise = lambda: self.rng.uniform(-d.feature_noise, d.feature_noise, (k, 2))  # noqa: E731
        corner = self.door_root[ids, :2] + np.column_stack([np.full(k, 0.03), -sign * 0.025])
        corner += np.column_stack([-0.05 * np.cos(theta), -sign * 0.05 * np.sin(theta)]) + noise()
        normal = np.column_stack([-np.cos(theta), -sign * np.sin(theta)]) + noise()
        normal /= np.linalg.norm(normal, axis=1, keepdims=True)
        self.door_corner[ids] = np.column_stack([corner, np.zeros(k)])
        self.door_normal[ids] = np.column_stack([normal, np.zeros(k)])

    def _place_door(self, ids: np.ndarray) -> None:
        mocap_pos, mocap_quat = self.sim.mocap_pos, self.sim.mocap_quat
        assert mocap_pos is not None and mocap_quat is not None  # the door frame is a mocap body
        mocap_pos[ids, 0] = self.door_root[ids]
        mocap_quat[ids, 0] = np.where(self.side_left[ids, None], FRAME_QUAT["left"], FRAME_QUAT["right"])

    def reset_task(self, ids: np.ndarray) -> None:
        self.gait_index[ids] = self.rng.uniform(0.0, 1.0, len(ids))  # the phase is re-drawn each episode
        self.first_open_step[ids] = 0

    def pre_reward_update(self) -> None:
        opened = door_opened(self.base_pos[:, 0] - self.start_pos[:, 0], self.hinge_angle)
        first = opened & (self.first_open_step == 0)
        self.first_open_step[first] = self.episode_step[first]

    @property
    def hinge_angle(self) -> np.ndarray:
        return self.sim.qpos[:, self.hinge_qpos]

    @property
    def hinge_velocity(self) -> np.ndarray:
        return self.sim.qvel[:, self.hinge_dof]

    def rear_swing_profile(self) -> np.ndarray:
        return alternating_swing_profile(self)

    # --- observations

    def phase_pair(self) -> np.ndarray:
        """[2p, -2p] with p the phase folded to [-0.5, 0.5]: mirroring shifts the
        phase by half a cycle, which swaps the two entries."""
        phi = self.gait_index
        p = np.where(phi <= 0.5, phi, 0.5 - phi)
        return np.column_stack([2 * p, -2 * p])

    def frame_terms(self) -> tuple[ObsTerm, ...]:
        joints = Joints(self.robot.symmetry)
        swap = Custom({"sagittal": ((1, 0), (1.0, 1.0))})
        return (
            ObsTerm(Field("projected_gravity", Polar()), lambda t: t.projected_gravity, noise=0.05),
            ObsTerm(Field("projected_forward", Polar()), lambda t: t.projected_forward, noise=0.05),
            ObsTerm(Field("joint_pos", joints), lambda t: t.joint_pos - t.default_q, noise=0.01),
            ObsTerm(Field("last_action", joints), lambda t: t.actions),
            ObsTerm(Field("phase", swap), lambda _: self.phase_pair()),
            ObsTerm(Field("base_position", Polar()), lambda t: t.base_pos, noise=0.05),
            ObsTerm(Field("door_corner", Polar()), lambda _: self.door_corner),
            ObsTerm(Field("door_normal", Polar()), lambda _: self.door_normal),
            ObsTerm(
                Field("door_side", Named(("right", "left"))),
                lambda _: np.column_stack([~self.side_left, self.side_left]),
            ),
        )

    @property
    def penalised_bodies(self) -> tuple[str, ...]:
        """Bodies whose contacts the critic sees and the collision term counts."""
        return self.robot.bodies("base", "thigh", "calf")

    def privileged_terms(self) -> tuple[ObsTerm, ...]:
        d = self.cfg.door
        return self.shared_privileged_terms(self.penalised_bodies) + (
            ObsTerm(
                Field("hinge_friction", Invariant()), lambda _: self.normalized(self.hinge_friction, d.hinge_friction)
            ),
            ObsTerm(Field("hinge_velocity", Invariant()), lambda _: self.hinge_velocity),
        )

    # --- rewards and terminations

    def upright_direction(self) -> np.ndarray:
        return R.upright_vector(self, self.cfg.upright_lean)

    def reward_terms(self) -> tuple[R.RewardTerm, ...]:
        lean, w, Term = self.cfg.upright_lean, self.cfg.rewards, R.RewardTerm
        return (
            Term("only_move_forward", w.only_move_forward, lambda: only_move_forward(self)),
            Term("face_forward", w.face_forward, lambda: 1.0 - np.cos(self.heading)),
            Term("not_too_upright", w.not_too_upright, lambda: not_too_upright(self)),
            Term("upright", w.upright, lambda: R.upright(self, lean)),
            Term("lift_up_linear", w.lift_up_linear, lambda: R.lift_up_linear(self, relative_to_feet=False)),
            *R.shared_penalties(self, self.penalised_bodies, swing_profile=lambda: alternating_feet_clearance(self)),
        )

    # --- terminations (TASKS.md): contact on the base, thighs or calves; a joint at
    # its limit; lifting a rear foot or jerking a joint while getting up; a front
    # foot down once the robot should walk on its rear legs

    @property
    def banned_bodies(self) -> tuple[str, ...]:
        return self.robot.bodies("base", "thigh", "calf")

    def termination_terms(self) -> dict[str, np.ndarray]:
        return {
            "contact": T.banned_contact(self, self.banned_bodies, self.robot.bodies("foot", "rear calf")),
            "joint_limit": T.joint_limit(self),
            "rear_foot_up": T.rear_foot_up(self),
            "joint_jump": T.joint_jump(self),
            "front_foot_down": front_foot_down(self),
        }

    # --- success, at the end of an episode (TASKS.md)

    def episode_outcomes(self, ids: np.ndarray) -> dict[str, np.ndarray]:
        """Adds success (at the episode's end), the hinge angle, and the time
        to completion: when the door was first open (NaN if it never was)."""
        out = super().episode_outcomes(ids)
        out["success"] = door_success(out["travel"], self.hinge_angle[ids], self.episode_step[ids]).astype(np.float64)
        out["door_angle"] = self.hinge_angle[ids].copy()
        first = self.first_open_step[ids]
        out["time_to_open"] = np.where(first > 0, first * self.dt, np.nan)
        return out

    def push_change(self, v: float) -> np.ndarray:
        """The reference's door pushes also take U(0, backward_push) m/s off v_x."""
        dv = super().push_change(v)
        dv[:, 0] -= self.rng.uniform(0.0, self.cfg.backward_push, self.num_envs)
        return dv

    def update_curricula(self, ids: np.ndarray, log: dict) -> None:
        if len(ids) == 0:
            return
        log["episode/success"] = float(np.mean(self.finished["success"]))
        log["episode/door_angle"] = float(np.mean(self.finished["door_angle"]))

    # --- mirroring

    def mirror_task_state(self, src: np.ndarray, dst: np.ndarray) -> None:
        self.side_left[dst] = ~self.side_left[src]
        for name in ("door_root", "door_corner", "door_normal"):
            getattr(self, name)[dst] = getattr(self, name)[src] * FLIP_Y  # points of the env frame and a polar vector
        self.first_open_step[dst] = self.first_open_step[src]
        for name in ("door_density", "hinge_friction", "hinge_damping"):
            getattr(self, name)[dst] = getattr(self, name)[src]
        self._place_door(np.concatenate([src, dst]))
