"""Equivariant and invariant networks, a symmetric policy distribution, and
export to plain torch modules."""

from skoop.nn.distributions import TiedGaussianDistribution, std_orbits
from skoop.nn.equivariant import (
    ACTIVATIONS,
    EquivariantLinear,
    EquivariantMLP,
    EquivariantNetwork,
    InvariantMLP,
    export_plain,
)

__all__ = [
    "ACTIVATIONS",
    "EquivariantLinear",
    "EquivariantMLP",
    "EquivariantNetwork",
    "InvariantMLP",
    "TiedGaussianDistribution",
    "export_plain",
    "std_orbits",
]
