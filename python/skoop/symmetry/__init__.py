"""Symmetry groups, checked representations and observation layouts.

Declare a robot's joint symmetry once (:class:`JointSymmetry`), a task's
observation once (:class:`ObservationLayout` of :class:`Field` s), and derive
every representation from them.
"""

from skoop.symmetry.group import C2, K4, ReflectionGroup, SymmetryError
from skoop.symmetry.layout import (
    MIRRORED_TOKENS,
    Axial,
    Custom,
    Field,
    Invariant,
    Joints,
    JointSymmetry,
    Kind,
    Named,
    ObservationLayout,
    Polar,
    VelocityCommand,
    mirror_name,
)
from skoop.symmetry.rep import IsotypicDecomposition, Rep, latent_rep

__all__ = [
    "C2",
    "K4",
    "MIRRORED_TOKENS",
    "Axial",
    "Custom",
    "Field",
    "Invariant",
    "IsotypicDecomposition",
    "JointSymmetry",
    "Joints",
    "Kind",
    "Named",
    "ObservationLayout",
    "Polar",
    "ReflectionGroup",
    "Rep",
    "SymmetryError",
    "VelocityCommand",
    "latent_rep",
    "mirror_name",
]
