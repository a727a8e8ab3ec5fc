"""What a legged robot must declare to be used by the tasks."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import astuple, dataclass, field
from functools import cached_property
from pathlib import Path

import mujoco
import numpy as np

from skoop.symmetry import JointSymmetry


@dataclass(frozen=True)
class UprightHeights:
    """Heights of the base (m above the rear feet, or above the ground for
    `walking`) at which the two-legged tasks' rewards pay. The defaults are the
    paper's, tuned for the Cyberdog 2; other robots scale them (see `scaled`)."""

    lift_low: float = 0.15  # lift_up_linear starts paying here ...
    lift_target: float = 0.42  # ... and pays in full here
    stand_low: float = 0.25  # the tracking terms' height_scale rises from 0 here ...
    stand_high: float = 0.35  # ... to 1 here
    walking: float = 0.35  # the door's only_move_forward counts above this base height

    def scaled(self, k: float) -> UprightHeights:
        """All heights times k: for a robot k times the size of the one these were tuned for."""
        return UprightHeights(*(k * h for h in astuple(self)))


@dataclass(frozen=True)
class RobotSpec:
    """A quadruped: its MJCF and the facts the tasks need.

    The MJCF holds the robot alone (tasks add terrain, doors and lights). It
    must name its free-joint body ``base_body``, its leg joints
    "<leg>_<kind>" for every leg and joint kind in this order, one position
    actuator per leg joint in the same order, bodies "<leg>_<link>" for
    ``links``, a contact sensor "contact_<body>" (data "found force") for the
    base and every link, and sensors "<leg>_foot_pos", "<leg>_foot_linvel",
    "<leg>_foot_angvel" (framepos / framelinvel / frameangvel of the foot).
    """

    name: str
    mjcf: Path
    legs: tuple[str, ...] = ("FL", "FR", "RL", "RR")
    joint_kinds: tuple[str, ...] = ("hip", "thigh", "calf")
    links: tuple[str, ...] = ("hip", "thigh", "calf", "foot")
    base_body: str = "base"
    #: joint angles (rad) by joint kind: the action offset, and the initial sitting pose
    default_pose: Mapping[str, float] = field(default_factory=dict)
    sit_pose: Mapping[str, float] = field(default_factory=dict)
    kp: float = 30.0
    kd: float = 3.0
    #: N m, for every joint or by joint kind
    torque_limit: float | Mapping[str, float] = 12.0
    action_scale: float = 0.25
    foot_radius: float = 0.019
    upright: UprightHeights = field(default_factory=UprightHeights)
    _body_groups: dict[tuple[str, ...], tuple[str, ...]] = field(
        default_factory=dict, init=False, repr=False, compare=False
    )
    #: joint kinds each reflection negates (see JointSymmetry.from_names)
    negated: Mapping[str, tuple[str, ...]] = field(
        default_factory=lambda: {"sagittal": ("hip",), "transversal": ("thigh", "calf")}
    )

    @property
    def joint_names(self) -> tuple[str, ...]:
        return tuple(f"{leg}_{kind}" for leg in self.legs for kind in self.joint_kinds)

    @property
    def num_joints(self) -> int:
        return len(self.joint_names)

    @cached_property
    def symmetry(self) -> JointSymmetry:
        return JointSymmetry.from_names(self.joint_names, self.negated)

    def pose(self, by_kind: Mapping[str, float]) -> np.ndarray:
        """Values in joint order from values per joint kind (joint angles, torque limits)."""
        return np.array([by_kind[k] for _ in self.legs for k in self.joint_kinds])

    @cached_property
    def joint_torque_limits(self) -> np.ndarray:
        """Torque limit of each joint, in joint order (N m; read-only: the torque
        penalty reads it every step)."""
        t = self.torque_limit
        limits = self.pose(t) if isinstance(t, Mapping) else np.full(self.num_joints, float(t))
        limits.flags.writeable = False
        return limits

    @property
    def front_legs(self) -> tuple[str, ...]:
        return tuple(leg for leg in self.legs if leg.startswith("F"))

    @property
    def rear_legs(self) -> tuple[str, ...]:
        return tuple(leg for leg in self.legs if leg.startswith("R"))

    def bodies(self, *groups: str) -> tuple[str, ...]:
        """Body names of groups, in the order given: "base", a link of every
        leg ("thigh"), or of the front or rear legs only ("front foot").
        Remembered per spec: task terminations ask for them every env step."""
        if groups not in self._body_groups:
            self._body_groups[groups] = self._resolve_bodies(groups)
        return self._body_groups[groups]

    def _resolve_bodies(self, groups: tuple[str, ...]) -> tuple[str, ...]:
        names: list[str] = []
        for group in groups:
            words = group.split()
            if words == ["base"]:
                names.append(self.base_body)
                continue
            sides = {"front": self.front_legs, "rear": self.rear_legs}
            legs = sides.get(words[0]) if len(words) == 2 else self.legs if len(words) == 1 else None
            if legs is None or words[-1] not in self.links:
                raise ValueError(
                    f"robot {self.name!r}: no body group {group!r}; groups are 'base', a link "
                    f"{list(self.links)}, or 'front <link>' / 'rear <link>'"
                )
            names += [f"{leg}_{words[-1]}" for leg in legs]
        return tuple(names)

    @property
    def contact_bodies(self) -> tuple[str, ...]:
        return (self.base_body,) + tuple(f"{leg}_{link}" for leg in self.legs for link in self.links)

    def spec(self) -> mujoco.MjSpec:
        """A fresh, editable MjSpec of the robot, checked against this declaration."""
        if not self.mjcf.is_file():
            raise FileNotFoundError(f"robot {self.name!r}: no MJCF at {self.mjcf}")
        spec = mujoco.MjSpec.from_file(str(self.mjcf))
        model = spec.compile()
        self.check(model)
        return spec

    def check(self, model: mujoco.MjModel) -> None:
        """Raise naming what the model lacks, if it does not match this spec."""
        problems = []
        body = model.body(self.base_body) if self.base_body in _names(model, mujoco.mjtObj.mjOBJ_BODY) else None
        if body is None or model.jnt_type[model.body_jntadr[body.id]] != mujoco.mjtJoint.mjJNT_FREE:
            problems.append(f"body {self.base_body!r} with a free joint")
        joints = [n for n in _names(model, mujoco.mjtObj.mjOBJ_JOINT) if n in self.joint_names]
        if joints != list(self.joint_names):
            problems.append(f"leg joints {list(self.joint_names)} in this order (found {joints})")
        acts = _names(model, mujoco.mjtObj.mjOBJ_ACTUATOR)
        targets = [_names(model, mujoco.mjtObj.mjOBJ_JOINT)[model.actuator_trnid[i, 0]] for i in range(model.nu)]
        if targets != list(self.joint_names):
            problems.append(f"one actuator per leg joint in joint order (found actuators {acts} on {targets})")
        sensors = set(_names(model, mujoco.mjtObj.mjOBJ_SENSOR))
        wanted = [f"contact_{b}" for b in self.contact_bodies]
        wanted += [f"{leg}_foot_{q}" for leg in self.legs for q in ("pos", "linvel", "angvel")]
        missing = [s for s in wanted if s not in sensors]
        if missing:
            problems.append(f"sensors {missing}")
        if problems:
            raise ValueError(f"robot {self.name!r} ({self.mjcf.name}) needs: " + "; ".join(problems))


def _names(model: mujoco.MjModel, kind: mujoco.mjtObj) -> list[str]:
    count = {
        mujoco.mjtObj.mjOBJ_BODY: model.nbody,
        mujoco.mjtObj.mjOBJ_JOINT: model.njnt,
        mujoco.mjtObj.mjOBJ_ACTUATOR: model.nu,
        mujoco.mjtObj.mjOBJ_SENSOR: model.nsensor,
    }[kind]
    return [mujoco.mj_id2name(model, kind, i) for i in range(count)]
