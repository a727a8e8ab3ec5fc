"""A Gaussian policy whose standard deviation respects the symmetry.

With a free std per action, mirrored joints can learn different exploration
noise and the stochastic policy stops being equivariant even when its mean is.
Tying the std across each orbit of the action representation (the joints a
reflection maps onto each other) makes pi(g a | g x) = pi(a | x) exactly.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from rsl_rl.modules.distribution import GaussianDistribution
from torch import nn
from torch.distributions import Normal

from skoop.symmetry import Rep, SymmetryError


def std_orbits(rep: Rep) -> list[int]:
    """Orbit id per coordinate of a signed-permutation representation: i and j
    share an id when some group element moves coordinate i to j."""
    if not rep.is_signed_permutation:
        raise SymmetryError(f"{rep.name!r} is not a signed permutation; a diagonal std cannot be tied over it")
    parent = list(range(rep.dim))

    def root(i: int) -> int:
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    for e in rep.group.elements:
        perm = rep.native(e).perm
        if perm is None:
            raise SymmetryError(f"{rep.name!r}: tied std needs a signed-permutation representation")
        for i, j in enumerate(perm):
            parent[root(int(i))] = root(int(j))
    ids: dict[int, int] = {}
    return [ids.setdefault(root(i), len(ids)) for i in range(rep.dim)]


class TiedGaussianDistribution(GaussianDistribution):
    """rsl-rl-lib's state-independent Gaussian with one std per orbit.

    Use from a model config as
    ``distribution_cfg={"class_name": "skoop.nn.distributions:TiedGaussianDistribution",
    "orbits": std_orbits(action_rep)}``.
    """

    def __init__(
        self,
        output_dim: int,
        orbits: Sequence[int],
        init_std: float = 1.0,
        std_range: tuple[float, float] = (1e-6, 1e6),
        std_type: str = "scalar",
        learn_std: bool = True,
    ) -> None:
        super().__init__(output_dim, init_std, std_range, std_type, learn_std)
        index = torch.as_tensor(list(orbits), dtype=torch.long)
        if index.shape != (output_dim,):
            raise ValueError(f"orbits must name one orbit per action ({output_dim}), got {len(index)}")
        count = int(index.max()) + 1
        if index.min() < 0 or sorted(set(index.tolist())) != list(range(count)):
            raise ValueError(f"orbit ids must be 0..k-1 with none missing, got {index.tolist()}")
        self.register_buffer("orbit_index", index, persistent=False)
        name = "std_param" if std_type == "scalar" else "log_std_param"
        per_action = getattr(self, name)
        setattr(self, name, nn.Parameter(per_action.detach()[:count].clone(), requires_grad=learn_std))

    def update(self, mlp_output: torch.Tensor) -> None:
        if self.std_type == "scalar":
            std = self.std_param[self.orbit_index].clamp(self.std_range[0], self.std_range[1])
        else:
            std = torch.exp(self.log_std_param[self.orbit_index].clamp(self.log_std_range[0], self.log_std_range[1]))
        self._distribution = Normal(mlp_output, std)
