"""The configuration of a legged task, as typed dataclasses: control and its
lag, domain randomisation, the reward curriculum, the CPU training aids, the
simulator overrides, and the shared penalty weights. Every field is a
setting (`env.<path>=value` on the command line, or a --config preset); each
task's config extends LeggedConfig with its own rewards and parameters."""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Literal

import mujoco

from skoop.envs.terminations import TerminationConfig


@dataclass
class ControlConfig:
    """Position PD inside MuJoCo: target = default + action_scale * a."""

    decimation: int = 4  # physics sub-steps per policy step (dt_sim 0.005 -> 50 Hz)
    swing_lag_substeps: int = 6  # a swing leg sees the action from 6 sub-steps ago
    stance_lag_substeps: int = 1
    # a foot whose centre is this far above the terrain is swinging (None: the robot's foot radius)
    swing_height: float | None = None
    action_clip: float = 100.0


@dataclass
class LinkMassRanges:
    """Mass added to each link of a leg, kg, by link (RobotSpec.links), drawn per
    env and link; a draw never takes away more than half of a link's mass."""

    hip: tuple[float, float] = (0.0, 0.1)
    thigh: tuple[float, float] = (-0.05, 0.05)
    calf: tuple[float, float] = (-0.05, 0.05)
    foot: tuple[float, float] = (-0.01, 0.01)


@dataclass
class RandomizationConfig:
    """Ranges drawn per env; set `enabled=False` for nominal physics."""

    enabled: bool = True
    friction: tuple[float, float] = (1.0, 3.0)
    restitution: tuple[float, float] = (0.0, 0.4)
    added_mass: tuple[float, float] = (-0.5, 0.5)  # kg on the base
    com_offset_xz: tuple[float, float] = (-0.01, 0.01)  # m, base centre of mass (y stays 0)
    joint_friction: tuple[float, float] = (0.03, 0.08)
    joint_damping: tuple[float, float] = (0.02, 0.06)
    link_masses: bool = True
    link_mass: LinkMassRanges = field(default_factory=LinkMassRanges)
    gain_factor: tuple[float, float] = (0.8, 1.2)  # Kp, Kd per joint, redrawn at each reset
    push_interval_s: float = 5.0
    push_velocity: float = 0.2  # m/s added to the base v_xy (0 disables pushes)
    observation_noise: bool = True


@dataclass
class RewardCurriculumConfig:
    """Negative weights start at `initial` x final and grow by `step` x final
    when the mean (clipped) episode reward of the envs resetting on a check
    step exceeds `threshold`. The reference compares the episode sum; TASKS.md
    says "per step", which with weights multiplied by dt could never reach 0.2."""

    enabled: bool = True
    initial: float = 0.6
    step: float = 0.2
    threshold: float = 0.2
    every_steps: int = 200


@dataclass
class AssistConfig:
    """A CPU training aid, off in the paper's presets (it changes the dynamics,
    so it is a task change): a virtual PD torque on the trunk toward the
    task's upright direction while the trunk is near it, so that balance is
    practised from the first iterations (the assistance curriculum of Yu, Turk
    and Liu 2018, "Learning symmetric and low-energy locomotion"). Rising stays
    the policy's own job. Its scale starts at 1 and adapts: every
    `every_steps` env steps it falls by `step` while the episodes that ended
    lasted more than `lower_above` x the episode length on average, and rises
    by `step` while they lasted less than `raise_below` x. Evaluation never
    assists."""

    kp: float = 0.0  # N m per unit sin(tilt) from the upright direction; 0: off
    kd: float = 0.0  # N m s/rad on the trunk's tilting rate (turning about the upright is free)
    gate_cos: float = 0.5  # assist only within acos(gate_cos) = 60 deg of upright
    every_steps: int = 24  # one PPO iteration of the recipe
    step: float = 0.02
    lower_above: float = 0.5
    raise_below: float = 0.25


@dataclass
class GravityReliefConfig:
    """A CPU training aid, off in the paper's presets (it changes the dynamics,
    so it is a task change): the envs' gravity is lowered by `share` x g at
    scale 1, so the standing robot tips more slowly (an inverted pendulum's
    rate grows as sqrt(g)) and the feedback that balances it needs smaller
    gains. Unlike the assist, nothing does the balancing for the policy: it
    only has more time. The scale starts at 1 and adapts by the assist's
    rule: every `every_steps` env steps it falls by `step` while the episodes
    that ended lasted more than `lower_above` x the episode length on
    average, and rises by `step` while they lasted less than `raise_below` x.
    Evaluation always has full gravity."""

    share: float = 0.0  # of g removed at scale 1, in [0, 1); 0: off
    every_steps: int = 24  # one PPO iteration of the recipe
    step: float = 0.02
    lower_above: float = 0.5
    raise_below: float = 0.25


@dataclass
class GaitPriorConfig:
    """A CPU training aid, off in the paper's presets (it changes what an action
    means, so it is a task change): the rear thighs' and calves' position
    targets get a stepping motion on the task's gait clock, the swing-height
    profile its feet_clearance asks for, from `allow_contact_steps` on (growing
    over `ramp_steps`). With point feet, balance on two legs needs steps, and
    PPO at CPU scale never finds them (docs/bipedal-tasks.md); with this prior
    the policy starts out stepping in place and has only to learn where to put
    the feet (at CPU scale it did not: the same document).
    Part of the controller, so evaluation keeps it: a run trained with it is
    evaluated with it. The joint offsets are per robot (the preset sets them):
    for the Cyberdog 2 standing on its rear legs, thigh -0.45 and calf +0.8 rad
    lift a foot by about 5 cm (the position Jacobian of its foot site)."""

    thigh: float = 0.0  # rad added to a rear thigh's target at the top of its swing; 0 and calf 0: off
    calf: float = 0.0  # rad added to a rear calf's target at the top of its swing
    ramp_steps: int = 20

    @property
    def on(self) -> bool:
        return bool(self.thigh or self.calf)


@dataclass
class PenaltyWeights:
    """The penalties every task shares (TASKS.md), multiplied by dt in the env;
    a task's reward weights extend this with its own terms. 0 disables a term."""

    feet_slip: float = -0.4
    feet_clearance: float = -300.0
    collision: float = -2.0
    torque_limits: float = -0.01
    rear_air: float = -0.5
    action_rate: float = -0.03
    action_q_diff: float = -1.0
    dof_vel: float = -1e-4
    dof_acc: float = -2.5e-7
    dof_pos_limits: float = -10.0
    foot_shift: float = -50.0


@dataclass
class PhysicsConfig:
    """Overrides of the robot model's simulator options (None: keep the model's).
    Sim-to-sim tests use them for a deliberately different simulation; with a
    new timestep, set control.decimation (and the lags) to keep the policy rate."""

    timestep: float | None = None
    integrator: Literal["Euler", "RK4", "implicit", "implicitfast"] | None = None
    cone: Literal["pyramidal", "elliptic"] | None = None
    solver: Literal["PGS", "CG", "Newton"] | None = None
    iterations: int | None = None
    ls_iterations: int | None = None
    impratio: float | None = None
    noslip_iterations: int | None = None
    # the contacts' impedance on every geom (MuJoCo solimp: dmin, dmax, width in
    # m); the closer dmax is to 1, the less a pressed foot sinks into the ground
    solimp: tuple[float, ...] | None = None

    def apply(self, model: mujoco.MjModel) -> None:
        enums = {
            "integrator": (mujoco.mjtIntegrator, "mjINT_"),
            "cone": (mujoco.mjtCone, "mjCONE_"),
            "solver": (mujoco.mjtSolver, "mjSOL_"),
        }
        for name, value in vars(self).items():
            if value is None:
                continue
            if name == "solimp":
                if len(value) != 3 or not 0 < value[0] <= value[1] < 1 or value[2] <= 0:
                    raise ValueError(
                        f"physics.solimp is (dmin, dmax, width) with 0 < dmin <= dmax < 1 and width > 0, got {value}"
                    )
                model.geom_solimp[:, :3] = value
                continue
            if name in enums:
                enum, prefix = enums[name]
                if not hasattr(enum, prefix + str(value).upper()):
                    raise ValueError(f"physics.{name}={value!r} is not a MuJoCo {name}")
                value = getattr(enum, prefix + str(value).upper())
            elif value <= 0 and name != "noslip_iterations":
                raise ValueError(f"physics.{name} must be positive, got {value}")
            setattr(model.opt, name, value)


@dataclass
class LeggedConfig:
    num_envs: int = 64
    seed: int = 0
    sim_threads: int = 0  # 0: all cores
    episode_length_s: float = 20.0
    history: int = 3
    control: ControlConfig = field(default_factory=ControlConfig)
    randomization: RandomizationConfig = field(default_factory=RandomizationConfig)
    rewards: PenaltyWeights = field(default_factory=PenaltyWeights)  # each task's extends it with its terms
    reward_curriculum: RewardCurriculumConfig = field(default_factory=RewardCurriculumConfig)
    allow_contact_steps: int = 30  # the first steps in which feet and rear calves may touch
    terminations: TerminationConfig = field(default_factory=TerminationConfig)
    joint_vel_scale: float = 0.0  # the reference feeds joint velocities x 0
    # A CPU training aid, off in the paper's presets (it changes the start-state
    # distribution, so it is a task change): this share of the envs that reset
    # continue instead from a copy of a random other env that stands on its rear
    # legs, so that balancing is practised from the first iterations rather than
    # only after every episode has learnt to rise. Evaluation never restarts.
    restart_from_standing: float = 0.0
    assist: AssistConfig = field(default_factory=AssistConfig)
    gravity_relief: GravityReliefConfig = field(default_factory=GravityReliefConfig)
    gait_prior: GaitPriorConfig = field(default_factory=GaitPriorConfig)
    # A change of the robot, off in the paper's presets (its feet are points):
    # each rear foot's sphere becomes a toe, a capsule of the foot's radius
    # from the foot's centre this far (m) along the foot's x axis, which points
    # ahead, horizontal, when the calf stands vertical as it does on the rear
    # legs (and up, clear of the ground, in the four-legged start). The stance
    # then has a support polygon to hold the centre of mass over, where on
    # point feet only stepping balances it (docs/bipedal-tasks.md). Unlike the
    # training aids it stays on in evaluation: it is the robot's body.
    rear_toe_length: float = 0.0
    # with a width (m), the toe is instead a flat box that wide and the
    # foot's diameter thick, beside the foot's sphere (kept as the heel):
    # a sole, whose support is wide as well as long
    rear_toe_width: float = 0.0
    eval_mode: bool = False  # no pushes, no observation noise, no curricula, no CoM offset
    ood_orientation_deg: float = 0.0  # initial roll, pitch, yaw each + U(+-this) (paper: 15)
    # overrides for robustness tests (None: use the randomisation)
    friction: float | None = None
    added_mass: float | None = None
    push_velocity: float | None = None
    armature: float | None = None
    physics: PhysicsConfig = field(default_factory=PhysicsConfig)
    # the physics engine: MuJoCo (training), or PyBullet for sim-to-sim
    # evaluation (envs/bullet.py; the robot on a plane; pip install 'skoop[bullet]')
    engine: Literal["mujoco", "bullet"] = "mujoco"

    def mirrored(self) -> LeggedConfig:
        """The configuration of the mirrored task (its sagittal mirror image):
        the same here, where every distribution is symmetric; tasks with a
        handed setting (a door side, fixed commands) flip it."""
        return replace(self)
