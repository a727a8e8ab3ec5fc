"""Equivariant linear layers and MLPs for reflection groups, in torch.

A layer W: R^{d_in} -> R^{d_out} is G-equivariant when W rho_in(g) = rho_out(g) W
for every g. Three parametrisations cover every case and build W cheaply:

- into ``c`` copies of the regular representation (hidden layers): the row
  block of element g is W_g = W_e rho_in(g), so one free c x d_in block
  defines W (a gather with signs per element, no matmul);
- out of regular copies into anything else (output heads): the column block
  of g is rho_out(g) V_e, one free d_out x c block;
- otherwise (the Koopman model's A and B): block-diagonal free matrices in the
  isotypic bases, W = sum_s Q_out,s B_s Q_in,s^T (Q = I when a representation
  is already in its isotypic basis, so A is plainly block diagonal).

All three are complete: they span every equivariant map. W is rebuilt on each
forward that records gradients (one build per optimizer step in PPO) and cached
otherwise (rollouts, evaluation), keyed on the parameters' versions.
:func:`export_plain` turns any module holding these layers into plain
``nn.Linear`` layers with no symmetry code left.
"""

from __future__ import annotations

import copy
import math

import numpy as np
import torch
from torch import nn
from torch.nn import functional as F

from skoop.nn.activations import ELU
from skoop.symmetry import Rep, SymmetryError

ACTIVATIONS: dict[str, type[nn.Module]] = {
    "elu": ELU,  # nn.ELU's function, fast on the CPU
    "relu": nn.ReLU,
    "selu": nn.SELU,
    "silu": nn.SiLU,
    "tanh": nn.Tanh,
    "leaky_relu": nn.LeakyReLU,
}


def plain_mlp(inputs: int, outputs: int, hidden: tuple[int, ...] | list[int], activation: str = "elu") -> nn.Sequential:
    """The ordinary MLP of the same widths (Linear, activation, ..., Linear)."""
    hidden = tuple(hidden)
    layers: list[nn.Module] = []
    for a, b in zip((inputs,) + hidden, hidden, strict=False):
        layers += [nn.Linear(a, b), ACTIVATIONS[activation]()]
    return nn.Sequential(*layers, nn.Linear(hidden[-1] if hidden else inputs, outputs))


class _RepAction(nn.Module):
    """rho(g) for every element g, applied from the left (rho X) or the right
    (X rho) of a matrix: by gather and sign for signed permutations, else by
    matmul. Buffers follow the module's device; they are kept in float64 and
    cast to the operand's dtype, so a float64 network stays exact."""

    def __init__(self, rep: Rep):
        super().__init__()
        self.order = rep.group.order
        self.signed = rep.is_signed_permutation
        # rho(identity) = I: skipping it halves the gathers of a C2 weight build
        self.identities = {g for g in rep.group.elements if np.array_equal(rep.matrix(g), np.eye(rep.dim))}
        # regular copies move whole element blocks: a gather over the short
        # block axis, several times faster than one over every coordinate
        # (forward and backward), which matters as the weights are built per step
        self.blocks = rep.regular_copies
        for g in rep.group.elements:
            if self.blocks is not None:
                nat = rep.native(g)
                block_of = np.asarray(nat.perm).reshape(rep.group.order, self.blocks)[:, 0] // self.blocks
                self.register_buffer(f"block_perm_{g}", torch.as_tensor(block_of), persistent=False)
                self.register_buffer(f"block_inv_{g}", torch.as_tensor(np.argsort(block_of)), persistent=False)
            elif self.signed:
                nat = rep.native(g)
                perm = torch.as_tensor(nat.perm)
                signs = torch.as_tensor(nat.signs, dtype=torch.float64)
                inv = torch.argsort(perm)
                self.register_buffer(f"perm_{g}", perm, persistent=False)
                self.register_buffer(f"signs_{g}", signs, persistent=False)
                self.register_buffer(f"inv_{g}", inv, persistent=False)
                self.register_buffer(f"inv_signs_{g}", signs[inv].clone(), persistent=False)
            else:
                self.register_buffer(f"matrix_{g}", _tensor(rep.matrix(g)), persistent=False)

    def left(self, g: int, x: torch.Tensor) -> torch.Tensor:
        """rho(g) @ x for x of shape (d, k)."""
        if g in self.identities:
            return x
        if self.blocks is not None:
            blocks = x.reshape(self.order, self.blocks, x.shape[1])
            return blocks.index_select(0, getattr(self, f"block_perm_{g}")).reshape(x.shape)
        if self.signed:
            return x.index_select(0, getattr(self, f"perm_{g}")) * getattr(self, f"signs_{g}").to(x.dtype)[:, None]
        return getattr(self, f"matrix_{g}").to(x.dtype) @ x

    def right(self, g: int, x: torch.Tensor) -> torch.Tensor:
        """x @ rho(g) for x of shape (k, d): column j takes column p^-1(j) of x."""
        if g in self.identities:
            return x
        if self.blocks is not None:
            blocks = x.reshape(x.shape[0], self.order, self.blocks)
            return blocks.index_select(1, getattr(self, f"block_inv_{g}")).reshape(x.shape)
        if self.signed:
            return x.index_select(1, getattr(self, f"inv_{g}")) * getattr(self, f"inv_signs_{g}").to(x.dtype)
        return x @ getattr(self, f"matrix_{g}").to(x.dtype)


class EquivariantLinear(nn.Module):
    q_bias: torch.Tensor  # a buffer (register_buffer), declared for the type checker
    """y = W x + b with W rho_in(g) = rho_out(g) W and b invariant."""

    def __init__(self, in_rep: Rep, out_rep: Rep, bias: bool = True):
        super().__init__()
        if in_rep.group != out_rep.group:
            raise SymmetryError(f"{in_rep.name!r} and {out_rep.name!r} are representations of different groups")
        self.in_rep, self.out_rep = in_rep, out_rep
        self.in_features, self.out_features = in_rep.dim, out_rep.dim
        group = in_rep.group
        if out_rep.regular_copies is not None:
            self.mode = "into_regular"
            copies = out_rep.regular_copies
            self.in_action = _RepAction(in_rep)
            self.free = nn.Parameter(_uniform((copies, in_rep.dim), in_rep.dim))
            self.bias_free = nn.Parameter(_uniform((copies,), in_rep.dim)) if bias else None
        elif in_rep.regular_copies is not None:
            self.mode = "from_regular"
            self.out_action = _RepAction(out_rep)
            self.free = nn.Parameter(_uniform((out_rep.dim, in_rep.regular_copies), in_rep.dim))
            self._init_isotypic_bias(bias)
        else:
            self.mode = "isotypic"
            iso_in, iso_out = in_rep.isotypic, out_rep.isotypic
            self.blocks = nn.ParameterList()
            self._block_irreps = []
            for s in group.irreps:
                n_out, n_in = iso_out.dims[s], iso_in.dims[s]
                if n_out and n_in:
                    self.blocks.append(nn.Parameter(_uniform((n_out, n_in), n_in)))
                    self._block_irreps.append(s)
            self._identity_bases = _is_identity(iso_in.basis) and _is_identity(iso_out.basis)
            for s in self._block_irreps:
                self.register_buffer(f"q_in_{s}", _tensor(iso_in.block(s)), persistent=False)
                self.register_buffer(f"q_out_{s}", _tensor(iso_out.block(s)), persistent=False)
            self._slices = (iso_in.slices, iso_out.slices)
            self._init_isotypic_bias(bias)
        self._cache: tuple[tuple, torch.Tensor, torch.Tensor | None] | None = None

    def _init_isotypic_bias(self, bias: bool) -> None:
        trivial = self.out_rep.isotypic.block(0)
        self.register_buffer("q_bias", _tensor(trivial), persistent=False)
        self.bias_free = (
            nn.Parameter(_uniform((trivial.shape[1],), self.in_features)) if bias and trivial.shape[1] else None
        )

    @property
    def num_free_parameters(self) -> int:
        """Dimension of the space of equivariant weights (bias excluded)."""
        if self.mode == "isotypic":
            return sum(b.numel() for b in self.blocks)
        return self.free.numel()

    def build(self) -> tuple[torch.Tensor, torch.Tensor | None]:
        """The dense weight (out x in) and bias from the free parameters."""
        order = self.in_rep.group.order
        if self.mode == "into_regular":
            w = torch.cat([self.in_action.right(g, self.free) for g in range(order)], dim=0)
            b = None if self.bias_free is None else self.bias_free.repeat(order)
            return w, b
        if self.mode == "from_regular":
            w = torch.cat([self.out_action.left(g, self.free) for g in range(order)], dim=1)
        else:
            dtype = self._dtype()
            w = torch.zeros(self.out_features, self.in_features, dtype=dtype, device=self.q_bias.device)
            sl_in, sl_out = self._slices
            for s, blk in zip(self._block_irreps, self.blocks, strict=True):
                if self._identity_bases:
                    w[sl_out[s], sl_in[s]] = blk
                else:
                    q_out, q_in = getattr(self, f"q_out_{s}").to(dtype), getattr(self, f"q_in_{s}").to(dtype)
                    w = w + q_out @ blk @ q_in.T
        b = None if self.bias_free is None else self.q_bias.to(self.bias_free.dtype) @ self.bias_free
        return w, b

    def weight_and_bias(self) -> tuple[torch.Tensor, torch.Tensor | None]:
        params = [p for p in self.parameters()]
        if torch.is_grad_enabled() and any(p.requires_grad for p in params):
            return self.build()
        key = tuple((p._version, p.data_ptr(), p.dtype, p.device) for p in params)
        if self._cache is None or self._cache[0] != key:
            with torch.no_grad():
                w, b = self.build()
            self._cache = (key, w, b)
        return self._cache[1], self._cache[2]

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        w, b = self.weight_and_bias()
        return F.linear(x, w, b)

    @torch.no_grad()
    def set_weight(self, weight: torch.Tensor | np.ndarray) -> None:
        """Set the free parameters to the equivariant projection of `weight`
        (exact when `weight` is equivariant, e.g. the identity for A = I)."""
        w = torch.as_tensor(np.asarray(weight), dtype=self._dtype(), device=self._device())
        if w.shape != (self.out_features, self.in_features):
            raise ValueError(f"weight must have shape {(self.out_features, self.in_features)}, got {tuple(w.shape)}")
        order = self.in_rep.group.order
        if self.mode == "into_regular":
            # Reynolds average: W_e = mean_g W_g rho_in(g)
            c = self.free.shape[0]
            terms = (self.in_action.right(g, w[g * c : (g + 1) * c]) for g in range(order))
            self.free.copy_(sum(terms, torch.zeros_like(self.free)) / order)
        elif self.mode == "from_regular":
            c = self.free.shape[1]
            terms = (self.out_action.left(g, w[:, g * c : (g + 1) * c]) for g in range(order))
            self.free.copy_(sum(terms, torch.zeros_like(self.free)) / order)
        else:
            for s, blk in zip(self._block_irreps, self.blocks, strict=True):
                q_out, q_in = getattr(self, f"q_out_{s}").to(w.dtype), getattr(self, f"q_in_{s}").to(w.dtype)
                blk.copy_(q_out.T @ w @ q_in)

    def to_linear(self) -> nn.Linear:
        """A plain nn.Linear computing the same function."""
        with torch.no_grad():
            w, b = self.build()
        lin = nn.Linear(self.in_features, self.out_features, bias=b is not None, device=w.device, dtype=w.dtype)
        with torch.no_grad():
            lin.weight.copy_(w)
            if b is not None:
                lin.bias.copy_(b)
        return lin

    def _dtype(self) -> torch.dtype:
        # a layer between representations sharing no irrep has no parameters
        p = next(self.parameters(), None)
        return torch.get_default_dtype() if p is None else p.dtype

    def _device(self) -> torch.device:
        p = next(self.parameters(), None)
        return self.q_bias.device if p is None else p.device

    def extra_repr(self) -> str:
        return (
            f"{self.in_rep.name!r} ({self.in_features}) -> {self.out_rep.name!r} ({self.out_features}), "
            f"{self.mode}, {self.num_free_parameters} free weights"
        )


class EquivariantMLP(nn.Sequential):
    """in_rep -> regular hidden layers (pointwise activation) -> out_rep.

    Hidden widths count scalars, as for a plain MLP of the same widths; each
    must be a multiple of the group order (width / |G| regular copies)."""

    def __init__(self, in_rep: Rep, out_rep: Rep, hidden_dims: list[int] | tuple[int, ...], activation: str = "elu"):
        group = in_rep.group
        if activation not in ACTIVATIONS:
            raise ValueError(f"activation {activation!r} is not one of {sorted(ACTIVATIONS)}")
        bad = [h for h in hidden_dims if h % group.order or h <= 0]
        if bad:
            raise SymmetryError(f"hidden widths {bad} are not positive multiples of the group order {group.order}")
        reps = (
            [in_rep]
            + [Rep.regular(group, h // group.order, name=f"regular x{h // group.order}") for h in hidden_dims]
            + [out_rep]
        )
        layers: list[nn.Module] = []
        for i, (a, b) in enumerate(zip(reps[:-1], reps[1:], strict=True)):
            layers.append(EquivariantLinear(a, b))
            if i < len(reps) - 2:
                layers.append(ACTIVATIONS[activation]())
        super().__init__(*layers)
        self.in_rep, self.out_rep = in_rep, out_rep


class EquivariantNetwork(EquivariantMLP):
    """EquivariantMLP with the signature rsl-rl-lib gives a model's network,
    ``network_cfg={"class_name": "skoop.nn:EquivariantNetwork", "in_rep": ...,
    "out_rep": ..., "hidden_dims": [...]}``; the dimensions must agree."""

    def __init__(
        self,
        input_dim: int,
        output_dim: int,
        in_rep: Rep,
        out_rep: Rep,
        hidden_dims=(256, 256, 256),
        activation: str = "elu",
    ):
        if (input_dim, output_dim) != (in_rep.dim, out_rep.dim):
            raise SymmetryError(
                f"the model feeds {input_dim} inputs and expects {output_dim} outputs, but the representations"
                f" have dimensions {in_rep.dim} ({in_rep.name!r}) and {out_rep.dim} ({out_rep.name!r})"
            )
        super().__init__(in_rep, out_rep, list(hidden_dims), activation)


class InvariantMLP(EquivariantMLP):
    """An MLP whose output is invariant: V(rho_in(g) x) = V(x) exactly, because
    its last layer maps onto the trivial representation."""

    def __init__(
        self, in_rep: Rep, hidden_dims: list[int] | tuple[int, ...], out_dim: int = 1, activation: str = "elu"
    ):
        super().__init__(in_rep, Rep.trivial(in_rep.group, out_dim), hidden_dims, activation)


def export_plain(module: nn.Module) -> nn.Module:
    """A copy of `module` with every equivariant layer replaced by nn.Linear,
    every EquivariantMLP by nn.Sequential and skoop's ELU by nn.ELU: the same outputs
    (to a float rounding of the activation), no symmetry code, only standard modules."""
    if isinstance(module, EquivariantLinear):
        return module.to_linear()
    if isinstance(module, ELU):
        return nn.ELU()
    if isinstance(module, EquivariantMLP):
        return nn.Sequential(*[export_plain(m) for m in module])
    out = copy.deepcopy(module)
    for name, child in module.named_children():
        setattr(out, name, export_plain(child))
    return out


def _uniform(shape: tuple[int, ...], fan_in: int) -> torch.Tensor:
    # nn.Linear's default scale: U(-1/sqrt(fan_in), 1/sqrt(fan_in))
    bound = 1.0 / math.sqrt(max(fan_in, 1))
    return torch.empty(shape).uniform_(-bound, bound)


def _tensor(a: np.ndarray) -> torch.Tensor:
    # float64 storage, cast at use: exact for float64 networks
    return torch.as_tensor(a, dtype=torch.float64)


def _is_identity(q: np.ndarray) -> bool:
    return q.shape[0] == q.shape[1] and np.array_equal(q, np.eye(q.shape[0]))
