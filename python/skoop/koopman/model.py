"""Koopman autoencoders with control: z = f(x), z' = A z + B u, x = f^-1(z).

- cDAE: MLP encoder and decoder, dense A (identity at start) and B (zero).
- ecDAE: equivariant encoder and decoder; the latent is laid out in its
  isotypic basis (trivial coordinates first), so the equivariant A is block
  diagonal over the isotypic subspaces and B maps the action representation
  equivariantly into the latent. ``latent_rep`` is that representation, which
  is what the critic must be told its latent input carries.

With ``constant_observable`` one latent coordinate (the first, trivial) is
fixed at 1, so A can carry an affine term. Models work on normalised states.
"""

from __future__ import annotations

import numpy as np
import torch
from torch import nn

from skoop.koopman.config import KoopmanConfig
from skoop.nn import EquivariantLinear, EquivariantMLP
from skoop.nn.equivariant import plain_mlp
from skoop.symmetry import Rep, SymmetryError, latent_rep


class KoopmanModel(nn.Module):
    def __init__(
        self,
        encoder: nn.Module,
        decoder: nn.Module,
        transition: nn.Module,
        control: nn.Module,
        latent_dim: int,
        constant_observable: bool,
        latent_rep: Rep | None = None,
    ):
        super().__init__()
        self.encoder, self.decoder = encoder, decoder
        self.transition, self.control = transition, control  # A, B: bias-free linear maps
        self.latent_dim = latent_dim
        self.constant_observable = constant_observable
        self.latent_rep = latent_rep

    def encode(self, x: torch.Tensor) -> torch.Tensor:
        """x (..., d), normalised -> z (..., n)."""
        z = self.encoder(x)
        if self.constant_observable:
            z = torch.cat([torch.ones_like(z[..., :1]), z], dim=-1)
        return z

    def decode(self, z: torch.Tensor) -> torch.Tensor:
        return self.decoder(z)

    def step(self, z: torch.Tensor, u: torch.Tensor) -> torch.Tensor:
        """z_{k+1} = A z_k + B u_k."""
        return self.transition(z) + self.control(u)

    def forecast(self, z0: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        """Roll the linear model from z0 (B, n) under actions (B, H, m) without
        re-encoding: z_{k+H} = A^H z_k + sum_i A^{H-1-i} B u_{k+i}. Returns (B, H, n)."""
        z, out = z0, []
        for i in range(actions.shape[1]):
            z = self.step(z, actions[:, i])
            out.append(z)
        return torch.stack(out, dim=1)

    def predict_latent(self, x: torch.Tensor, u: torch.Tensor | None = None) -> torch.Tensor:
        """z_k = f(x_k), or with an action z_{k+1} = A f(x_k) + B u_k."""
        z = self.encode(x)
        return z if u is None else self.step(z, u)

    def matrices(self) -> tuple[np.ndarray, np.ndarray]:
        """A (n x n) and B (n x m) as float64 arrays, in the latent's own basis."""
        with torch.no_grad():
            a = _weight(self.transition).detach().cpu().double().numpy()
            b = _weight(self.control).detach().cpu().double().numpy()
        return a, b


def _weight(layer: nn.Module) -> torch.Tensor:
    if isinstance(layer, EquivariantLinear):
        return layer.build()[0]
    if isinstance(layer, nn.Linear):
        return layer.weight
    raise TypeError(f"no weight matrix in a {type(layer).__name__}")


def latent_dim(cfg: KoopmanConfig, state_dim: int) -> int:
    return cfg.latent_multiplier * state_dim


def build_cdae(cfg: KoopmanConfig, state_dim: int, action_dim: int) -> KoopmanModel:
    n = latent_dim(cfg, state_dim)
    learned = n - int(cfg.constant_observable)
    if learned < 1:
        raise ValueError(f"latent dimension {n} leaves no learned coordinate")
    transition = nn.Linear(n, n, bias=False)
    control = nn.Linear(action_dim, n, bias=False)
    with torch.no_grad():
        transition.weight.copy_(torch.eye(n))
        control.weight.zero_()
    return KoopmanModel(
        encoder=plain_mlp(state_dim, learned, cfg.hidden_dims, cfg.activation),
        decoder=plain_mlp(n, state_dim, cfg.hidden_dims, cfg.activation),
        transition=transition,
        control=control,
        latent_dim=n,
        constant_observable=cfg.constant_observable,
    )


def build_ecdae(cfg: KoopmanConfig, state_rep: Rep, action_rep: Rep) -> KoopmanModel:
    group = state_rep.group
    if action_rep.group != group:
        raise SymmetryError("state and action representations belong to different groups")
    latent = latent_rep(state_rep, cfg.latent_multiplier)
    learned_dims = list(latent.isotypic.dims)
    if cfg.constant_observable:
        if learned_dims[0] < 2:
            raise SymmetryError("a constant observable needs at least two trivial latent coordinates")
        learned_dims[0] -= 1  # the constant takes the first trivial coordinate
    learned = Rep.isotypic_layout(group, learned_dims, "koopman latent (learned part)")
    hidden = list(cfg.hidden_dims)
    transition = EquivariantLinear(latent, latent, bias=False)
    transition.set_weight(np.eye(latent.dim))
    control = EquivariantLinear(action_rep, latent, bias=False)
    control.set_weight(np.zeros((latent.dim, action_rep.dim)))
    return KoopmanModel(
        encoder=EquivariantMLP(state_rep, learned, hidden, cfg.activation),
        decoder=EquivariantMLP(latent, state_rep, hidden, cfg.activation),
        transition=transition,
        control=control,
        latent_dim=latent.dim,
        constant_observable=cfg.constant_observable,
        latent_rep=latent,
    )


def build_model(
    cfg: KoopmanConfig, state_dim: int, action_dim: int, state_rep: Rep | None = None, action_rep: Rep | None = None
) -> KoopmanModel:
    """The model `cfg.kind` names; the ecDAE needs the state and action representations."""
    if cfg.kind == "cdae":
        return build_cdae(cfg, state_dim, action_dim)
    if state_rep is None or action_rep is None:
        raise SymmetryError("the ecDAE needs the state and action representations")
    if (state_rep.dim, action_rep.dim) != (state_dim, action_dim):
        raise SymmetryError(
            f"representations of dimension {state_rep.dim}/{action_rep.dim} "
            f"for a state/action of {state_dim}/{action_dim}"
        )
    return build_ecdae(cfg, state_rep, action_rep)
