"""Running mean/std of the Koopman state, optionally symmetrised.

Hand-written rather than rsl-rl-lib's EmpiricalNormalization because the
equivariant model needs statistics that respect the symmetry: normalising
with a mean that is not invariant, or stds that differ between mirrored
coordinates, would break equivariance before the encoder sees the data. With
a representation given, the statistics are those of the data together with
its images under the group (as if every state were also seen mirrored).
"""

from __future__ import annotations

import numpy as np
import torch
from torch import nn

from skoop.symmetry import Rep, SymmetryError


class RunningNormalizer(nn.Module):
    def __init__(self, dim: int, symmetry: Rep | None = None, eps: float = 1e-8):
        super().__init__()
        if symmetry is not None:
            if symmetry.dim != dim:
                raise SymmetryError(f"normaliser of dimension {dim} given a representation of dimension {symmetry.dim}")
            if not symmetry.is_signed_permutation:
                raise SymmetryError("a symmetric normaliser needs a signed-permutation representation")
        self.symmetry = symmetry
        self.eps = eps
        self.register_buffer("count", torch.zeros((), dtype=torch.float64))
        self.register_buffer("mean", torch.zeros(dim, dtype=torch.float64))
        self.register_buffer("m2", torch.zeros(dim, dtype=torch.float64))  # sum of squared deviations
        # the group's matrices, made once (statistics() runs on every critic call); not saved
        if symmetry is not None:
            mats = np.stack([symmetry.matrix(e) for e in symmetry.group.elements])
            self.register_buffer("group_matrices", torch.as_tensor(mats, dtype=torch.float64), persistent=False)

    @torch.no_grad()
    def update(self, x: np.ndarray | torch.Tensor) -> None:
        """Merge a batch (N, dim) into the statistics (Chan et al.'s parallel Welford)."""
        x = torch.as_tensor(np.asarray(x) if not isinstance(x, torch.Tensor) else x, dtype=torch.float64)
        x = x.reshape(-1, self.mean.shape[0]).to(self.mean.device)
        n = x.shape[0]
        if n == 0:
            return
        if not torch.isfinite(x).all():
            raise ValueError("normaliser update received NaN or infinite states")
        batch_mean = x.mean(0)
        batch_m2 = ((x - batch_mean) ** 2).sum(0)
        total = self.count + n
        delta = batch_mean - self.mean
        self.mean += delta * (n / total)
        self.m2 += batch_m2 + delta**2 * (self.count * n / total)
        self.count.copy_(total)

    def statistics(self) -> tuple[torch.Tensor, torch.Tensor]:
        """(mean, std) as used, symmetrised when a representation is set."""
        if self.count < 2:
            return torch.zeros_like(self.mean), torch.ones_like(self.mean)
        mean, var = self.mean, self.m2 / (self.count - 1)
        if self.symmetry is not None:
            # the statistics of the data together with its images under the
            # group: each image has mean rho(g) mu and variances |rho(g)| var,
            # and spreads around the common mean by its offset from it
            mats, order = self.group_matrices, self.symmetry.group.order
            images = [m @ mean for m in mats]
            mean = sum(images) / order
            var = sum(m.abs() @ var + (image - mean) ** 2 for m, image in zip(mats, images)) / order
        # a coordinate that does not vary in the data (a flag always set, a
        # height always 0) is only centred: dividing by its ~0 std would turn
        # an unseen value of it (the mirrored door) into an input of 10^4
        return mean, torch.where(var > self.eps, torch.sqrt(var + self.eps), torch.ones_like(var))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        mean, std = self.statistics()
        return (x - mean.to(x.dtype)) / std.to(x.dtype)

    def denormalize(self, x: torch.Tensor) -> torch.Tensor:
        mean, std = self.statistics()
        return x * std.to(x.dtype) + mean.to(x.dtype)
