"""Equivariant and invariant networks, a symmetric policy distribution, a CPU-fast
ELU, and export to plain torch modules."""

from skoop.nn.activations import ELU, use_fast_elu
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
    "ELU",
    "EquivariantLinear",
    "EquivariantMLP",
    "EquivariantNetwork",
    "InvariantMLP",
    "TiedGaussianDistribution",
    "export_plain",
    "std_orbits",
    "use_fast_elu",
]
