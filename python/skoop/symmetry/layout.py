"""Observation layouts: named fields, each with a symmetry kind.

A task declares its observation once as a layout; the representation of the
observation (and of histories of it) is derived here, so no index list is
ever written by hand twice. How each kind transforms:

| kind | sagittal (mirror y) | transversal (mirror x) |
|---|---|---|
| ``Polar`` (x, y, z) | (x, -y, z) | (-x, y, z) |
| ``Axial`` (wx, wy, wz) | (-wx, wy, -wz) | (wx, -wy, -wz) |
| ``VelocityCommand`` (vx, vy, wz) | (vx, -vy, -wz) | (-vx, vy, -wz) |
| ``Invariant`` | unchanged | unchanged |
| ``Named`` (per-leg / per-body / side values) | entries swap by mirrored name | likewise |
| ``Joints`` | the robot's joint symmetry (``signed=False``: permutation only) | likewise |

Names mirror token by token ("FL_thigh" <-> "FR_thigh", "right" <-> "left"),
see :data:`MIRRORED_TOKENS`.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from skoop.symmetry.group import ReflectionGroup, SymmetryError
from skoop.symmetry.rep import Rep

Action = tuple[tuple[int, ...], tuple[float, ...]]

#: How name tokens (split on "_") change under each reflection.
MIRRORED_TOKENS: Mapping[str, Mapping[str, str]] = {
    "sagittal": {"FL": "FR", "FR": "FL", "RL": "RR", "RR": "RL", "left": "right", "right": "left", "L": "R", "R": "L"},
    "transversal": {"FL": "RL", "RL": "FL", "FR": "RR", "RR": "FR", "front": "rear", "rear": "front"},
}


def mirror_name(name: str, generator: str) -> str:
    """The name of the part that `name` maps to under `generator`."""
    if generator not in MIRRORED_TOKENS:
        raise SymmetryError(f"no naming rule for generator {generator!r} (known: {sorted(MIRRORED_TOKENS)})")
    table = MIRRORED_TOKENS[generator]
    return "_".join(table.get(tok, tok) for tok in name.split("_"))


def _diagonal(signs: Sequence[float]) -> Action:
    return tuple(range(len(signs))), tuple(float(s) for s in signs)


class Kind:
    """How one field's coordinates transform; subclasses define `dim` and `action`."""

    dim: int

    def action(self, generator: str) -> Action:
        raise NotImplementedError

    def _unknown(self, generator: str) -> SymmetryError:
        return SymmetryError(f"{type(self).__name__} has no action for generator {generator!r}")


class _SignedAxes(Kind):
    """Three coordinates that each reflection only negates, per `SIGNS`."""

    dim = 3
    SIGNS: Mapping[str, tuple[int, int, int]] = {}

    def action(self, generator: str) -> Action:
        if generator not in self.SIGNS:
            raise self._unknown(generator)
        return _diagonal(self.SIGNS[generator])

    def __eq__(self, other: object) -> bool:
        return type(self) is type(other)

    def __hash__(self) -> int:
        return hash(type(self))

    def __repr__(self) -> str:
        return f"{type(self).__name__}()"


class Polar(_SignedAxes):
    """A vector in the body frame (gravity, velocity, position, normal): R v."""

    SIGNS = {"sagittal": (1, -1, 1), "transversal": (-1, 1, 1)}


class Axial(_SignedAxes):
    """A pseudo-vector in the body frame (angular velocity): det(R) R w."""

    SIGNS = {"sagittal": (-1, 1, -1), "transversal": (1, -1, -1)}


class VelocityCommand(_SignedAxes):
    """A command [v_x, v_y, w_z]: a planar polar vector and a yaw rate."""

    SIGNS = {"sagittal": (1, -1, -1), "transversal": (-1, 1, -1)}


@dataclass(frozen=True)
class Invariant(Kind):
    """Scalars no reflection changes (friction, mass, restitution, time)."""

    dim: int = 1

    def action(self, generator: str) -> Action:
        return _diagonal([1.0] * self.dim)


@dataclass(frozen=True)
class Named(Kind):
    """One value per named part (legs, bodies, sides): a reflection moves the
    value of each part to its mirrored part, found by :func:`mirror_name`."""

    names: tuple[str, ...]

    @property
    def dim(self) -> int:  # type: ignore[override]
        return len(self.names)

    def action(self, generator: str) -> Action:
        perm = []
        for n in self.names:
            m = mirror_name(n, generator)
            if m not in self.names:
                raise SymmetryError(f"{n!r} mirrors to {m!r} under {generator!r}, which is not among {self.names}")
            perm.append(self.names.index(m))
        return tuple(perm), (1.0,) * len(perm)


@dataclass(frozen=True)
class Joints(Kind):
    """Joint-space values. Signed ones (positions, velocities, actions,
    torques) follow the robot's joint reflection; unsigned per-joint
    magnitudes (friction, damping, gain factors) only move with their joint."""

    symmetry: JointSymmetry
    signed: bool = True

    @property
    def dim(self) -> int:  # type: ignore[override]
        return len(self.symmetry.joint_names)

    def action(self, generator: str) -> Action:
        perm, signs = self.symmetry.action(generator)
        return (perm, signs) if self.signed else (perm, (1.0,) * len(perm))


@dataclass(frozen=True)
class Custom(Kind):
    """Escape hatch: (perm, signs) per generator, (rho x)_i = signs[i] * x[perm[i]]."""

    actions: Mapping[str, Action]

    @property
    def dim(self) -> int:  # type: ignore[override]
        return len(next(iter(self.actions.values()))[0])

    def action(self, generator: str) -> Action:
        if generator not in self.actions:
            raise self._unknown(generator)
        return self.actions[generator]


@dataclass(frozen=True)
class JointSymmetry:
    """A robot's joint-space reflection(s), declared once per robot."""

    joint_names: tuple[str, ...]
    actions: Mapping[str, Action]

    @classmethod
    def from_names(
        cls,
        joint_names: Sequence[str],
        negated: Mapping[str, Sequence[str]] | None = None,
    ) -> JointSymmetry:
        """Derive the reflections from joint names "<leg>_<joint>" (e.g. "FL_hip").

        Each joint maps to the joint of the mirrored leg (:func:`mirror_name`),
        negated when its type is listed in ``negated[generator]``. The default
        is the usual quadruped convention: the sagittal reflection negates the
        hip abduction joints, the transversal one the thigh and calf pitch.
        """
        names = tuple(joint_names)
        if negated is None:
            negated = {"sagittal": ("hip",), "transversal": ("thigh", "calf")}
        actions = {}
        for gen, neg in negated.items():
            perm, signs = [], []
            for n in names:
                m = mirror_name(n, gen)
                if m not in names:
                    raise SymmetryError(f"joint {n!r} mirrors to {m!r} under {gen!r}, which the robot lacks")
                perm.append(names.index(m))
                signs.append(-1.0 if n.split("_")[-1] in neg else 1.0)
            actions[gen] = (tuple(perm), tuple(signs))
        return cls(names, actions)

    def action(self, generator: str) -> Action:
        if generator not in self.actions:
            raise SymmetryError(f"the robot declares no joint action for generator {generator!r}")
        return self.actions[generator]

    def rep(self, group: ReflectionGroup, name: str = "joints") -> Rep:
        return Rep.signed_perm(group, {g: self.action(g) for g in group.generators}, name)


@dataclass(frozen=True)
class Field:
    """One named slice of an observation. `scale` multiplies the raw quantity
    when the observation is built (a number, or one per coordinate)."""

    name: str
    kind: Kind
    scale: float | tuple[float, ...] = 1.0

    def __post_init__(self) -> None:
        if isinstance(self.scale, tuple) and len(self.scale) != self.kind.dim:
            raise SymmetryError(f"field {self.name!r}: {len(self.scale)} scales for {self.kind.dim} coordinates")


@dataclass(frozen=True)
class ObservationLayout:
    """An ordered set of fields; the observation vector is their concatenation."""

    fields: tuple[Field, ...]
    name: str = "observation"
    _index: dict[str, int] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        names = [f.name for f in self.fields]
        dup = sorted({n for n in names if names.count(n) > 1})
        if dup:
            raise SymmetryError(f"layout {self.name!r} repeats field names {dup}")
        if not self.fields:
            raise SymmetryError(f"layout {self.name!r} has no fields")
        object.__setattr__(self, "_index", {n: i for i, n in enumerate(names)})

    @cached_property
    def offsets(self) -> tuple[int, ...]:
        return tuple(np.cumsum([0] + [f.kind.dim for f in self.fields]).tolist())

    @property
    def dim(self) -> int:
        return self.offsets[-1]

    def slice(self, name: str) -> slice:
        if name not in self._index:
            raise KeyError(f"layout {self.name!r} has no field {name!r} (fields: {list(self._index)})")
        i = self._index[name]
        return slice(self.offsets[i], self.offsets[i + 1])

    def field_at(self, index: int) -> Field:
        """The field that holds coordinate `index`."""
        if not 0 <= index < self.dim:
            raise IndexError(f"coordinate {index} is outside layout {self.name!r} of dimension {self.dim}")
        return self.fields[int(np.searchsorted(self.offsets, index, side="right")) - 1]

    def scales(self) -> np.ndarray:
        return np.concatenate(
            [np.broadcast_to(np.asarray(f.scale, dtype=np.float64), (f.kind.dim,)) for f in self.fields]
        )

    def __add__(self, other: ObservationLayout) -> ObservationLayout:
        return ObservationLayout(self.fields + other.fields, f"{self.name}+{other.name}")

    def history(self, frames: int) -> ObservationLayout:
        """`frames` copies of this layout, oldest first; fields are renamed
        "<name>@t-k" (k = 0 for the newest frame)."""
        if frames < 1:
            raise SymmetryError(f"a history needs at least one frame, got {frames}")
        fields = tuple(
            Field(f"{f.name}@t-{k}", f.kind, f.scale) for k in range(frames - 1, -1, -1) for f in self.fields
        )
        return ObservationLayout(fields, f"{self.name} x{frames}")

    def rep(self, group: ReflectionGroup) -> Rep:
        """The representation of this observation, from its fields' kinds."""
        actions = {}
        for gen in group.generators:
            perm: list[int] = []
            signs: list[float] = []
            for f, off in zip(self.fields, self.offsets, strict=False):
                try:
                    p, s = f.kind.action(gen)
                except SymmetryError as e:
                    raise SymmetryError(f"layout {self.name!r}, field {f.name!r}: {e}") from None
                if len(p) != f.kind.dim:
                    raise SymmetryError(f"field {f.name!r}: action of {gen!r} has {len(p)} entries, not {f.kind.dim}")
                perm.extend(off + i for i in p)
                signs.extend(s)
            actions[gen] = (perm, signs)
        try:
            return Rep.signed_perm(group, actions, self.name)
        except SymmetryError as e:
            raise SymmetryError(f"layout {self.name!r}: {e}") from None
