"""Running mean/std of the Koopman state, optionally symmetrised.

Hand-written rather than rsl-rl-lib's EmpiricalNormalization because the
equivariant model needs statistics that respect the symmetry: normalising
with a mean that is not invariant, or stds that differ between mirrored
coordinates, would break equivariance before the encoder sees the data. With
a representation given, the statistics are those of the data together with
its images under the group (as if every state were also seen mirrored).

Batches are staged and join the statistics at :meth:`RunningNormalizer.commit`:
the Koopman trainer commits once per rollout, so that every latent of a
rollout, and the critic values computed from them, uses the same statistics.
"""

from __future__ import annotations

import numpy as np
import torch
from torch import nn

from skoop.distributed import merged_summaries
from skoop.symmetry import Rep, SymmetryError


class RunningNormalizer(nn.Module):
    count: torch.Tensor  # buffers (register_buffer), declared for the type checker
    mean: torch.Tensor
    m2: torch.Tensor
    group_matrices: torch.Tensor

    def __init__(self, dim: int, symmetry: Rep | None = None, eps: float = 1e-8):
        super().__init__()
        if symmetry is not None:
            if symmetry.dim != dim:
                raise SymmetryError(f"normaliser of dimension {dim} given a representation of dimension {symmetry.dim}")
            if not symmetry.is_signed_permutation:
                raise SymmetryError("a symmetric normaliser needs a signed-permutation representation")
        self.symmetry = symmetry
        self.eps = eps
        # the process group whose ranks' staged states merge at each commit
        # (skoop.distributed); None in a one-process run
        self.group: object | None = None
        self.register_buffer("count", torch.zeros((), dtype=torch.float64))
        self.register_buffer("mean", torch.zeros(dim, dtype=torch.float64))
        self.register_buffer("m2", torch.zeros(dim, dtype=torch.float64))  # sum of squared deviations
        # batches staged since the last commit, as (count, mean, m2) in float64
        # numpy: states arrive from the simulator on the CPU, and staging them
        # there costs a GPU run no transfer or wait per env step
        self._staged = _empty_summary(dim)
        # the group's matrices, made once (statistics() runs on every critic call); not saved
        if symmetry is not None:
            mats = np.stack([symmetry.matrix(e) for e in symmetry.group.elements])
            self.register_buffer("group_matrices", torch.as_tensor(mats, dtype=torch.float64), persistent=False)

    def stage(self, x: np.ndarray | torch.Tensor) -> None:
        """Add a batch (N, dim) to the staged data; the statistics in use change at :meth:`commit`."""
        x = (x.detach().cpu().numpy() if isinstance(x, torch.Tensor) else np.asarray(x)).astype(np.float64, copy=False)
        x = x.reshape(-1, self.mean.shape[0])
        if x.shape[0] == 0:
            return
        if not np.isfinite(x).all():
            raise ValueError("normaliser update received NaN or infinite states")
        batch_mean = x.mean(0)
        count, mean, m2 = self._staged
        self._staged = _merged(count, mean, m2, x.shape[0], batch_mean, ((x - batch_mean) ** 2).sum(0))

    @torch.no_grad()
    def commit(self) -> None:
        """Merge the staged data into the statistics in use; with a process
        group, every rank's staged data (the ranks stage equal counts at the
        same steps, so they all take part or none)."""
        n, staged_mean, staged_m2 = self._staged
        if n == 0:
            return
        if self.group is not None:
            n, staged_mean, staged_m2 = merged_summaries(n, staged_mean, staged_m2, self.group, _merged)

        def as_buffer(a):
            return torch.as_tensor(a, dtype=torch.float64, device=self.mean.device)

        count, mean, m2 = _merged(self.count, self.mean, self.m2, n, as_buffer(staged_mean), as_buffer(staged_m2))
        self.count.copy_(count)
        self.mean.copy_(mean)
        self.m2.copy_(m2)
        self._staged = _empty_summary(self.mean.shape[0])

    @property
    def staged_count(self) -> int:
        """How many staged states wait for the next commit."""
        return int(self._staged[0])

    def update(self, x: np.ndarray | torch.Tensor) -> None:
        """Stage a batch and commit: the statistics include it at once."""
        self.stage(x)
        self.commit()

    def statistics(self) -> tuple[torch.Tensor, torch.Tensor]:
        """(mean, std) as used, symmetrised when a representation is set; the
        identity before two states are in. Free of branches on the buffers'
        values, so a call on the GPU does not wait for it."""
        valid = self.count >= 2
        mean, var = self.mean, self.m2 / (self.count - 1).clamp_min(1)
        if self.symmetry is not None:
            # the statistics of the data together with its images under the
            # group: each image has mean rho(g) mu and variances |rho(g)| var,
            # and spreads around the common mean by its offset from it
            mats, order = self.group_matrices, self.symmetry.group.order
            images = [m @ mean for m in mats]
            mean = torch.stack(images).sum(0) / order
            var = (
                torch.stack([m.abs() @ var + (image - mean) ** 2 for m, image in zip(mats, images, strict=True)]).sum(0)
                / order
            )
        # a coordinate that does not vary in the data (a flag always set, a
        # height always 0) is only centred: dividing by its ~0 std would turn
        # an unseen value of it (the mirrored door) into an input of 10^4
        std = torch.where(valid & (var > self.eps), torch.sqrt(var + self.eps), torch.ones_like(var))
        return torch.where(valid, mean, torch.zeros_like(mean)), std

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        mean, std = self.statistics()
        return (x - mean.to(x.dtype)) / std.to(x.dtype)

    def denormalize(self, x: torch.Tensor) -> torch.Tensor:
        mean, std = self.statistics()
        return x * std.to(x.dtype) + mean.to(x.dtype)

    # the staged data goes into checkpoints too (a Ctrl-C comes mid-rollout)
    def get_extra_state(self) -> dict:
        return _summary_state(*self._staged)

    def set_extra_state(self, state: dict) -> None:
        self._staged = (
            float(state["staged_count"]),
            np.array(state["staged_mean"], dtype=np.float64),
            np.array(state["staged_m2"], dtype=np.float64),
        )

    def _load_from_state_dict(self, state_dict, prefix, *args, **kwargs):
        # a checkpoint from before staging existed has nothing staged
        state_dict.setdefault(prefix + "_extra_state", _summary_state(*_empty_summary(self.mean.shape[0])))
        super()._load_from_state_dict(state_dict, prefix, *args, **kwargs)


def _empty_summary(dim: int) -> tuple[float, np.ndarray, np.ndarray]:
    return 0.0, np.zeros(dim), np.zeros(dim)


def _summary_state(count: float, mean: np.ndarray, m2: np.ndarray) -> dict:
    return {"staged_count": count, "staged_mean": mean.copy(), "staged_m2": m2.copy()}


def _merged(count, mean, m2, n, batch_mean, batch_m2):
    """(count, mean, m2) with n more samples of mean batch_mean and squared
    deviations batch_m2 folded in (Chan et al.'s parallel Welford); works on
    numpy arrays and on tensors alike."""
    total = count + n
    delta = batch_mean - mean
    return total, mean + delta * (n / total), m2 + batch_m2 + delta**2 * (count * n / total)
