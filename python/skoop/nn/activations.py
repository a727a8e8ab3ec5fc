"""ELU for training on the CPU.

torch's CPU ELU kernel evaluates expm1 (pytorch#173968, 2026), and this vector library's
expm1 is some 25 times slower than its exp: with torch 2.16 on this machine's AVX-512
cores, F.elu of a (1536, 256) batch takes longer than the (1536, 256) x (256, 128)
product after it, so at the CPU recipe's widths ELU was the largest single cost of a PPO
update and of a rollout step. :class:`ELU` computes the same function from vectorised
primitives, max(x, exp(min(x, 0)) - 1), and its gradient from the output (1 where
y > 0, else y + 1 = exp(x)). It differs from F.elu by one float rounding of
exp(x) - 1 (at most ~6e-8 in float32). Off the CPU, and while tracing, it is F.elu.
Measured on this project's machine only (an AMD EPYC, torch 2.16): `skoop bench nn`
times both wherever it runs. Where torch's kernel is vectorised well, this one's four
passes over memory may cost a little more than its one; it is chosen always rather than
by timing, so that a run's numbers do not depend on a measurement.

Every network skoop builds uses it: skoop's own MLPs through ``ACTIVATIONS`` and
rsl-rl-lib's models through :func:`use_fast_elu`, which swaps their ``nn.ELU`` modules
(``skoop.rl.ppo.FastEluMLPModel``, the model class that the rsl-rl-lib config names).
"""

from __future__ import annotations

import torch
from torch import nn
from torch.nn import functional as F


class _ELUFunction(torch.autograd.Function):
    @staticmethod
    def forward(ctx, x: torch.Tensor) -> torch.Tensor:
        # exp(x) - 1 >= x everywhere, with equality only at 0, so the max picks the right branch
        y = torch.clamp(x, max=0).exp_().sub_(1)
        y = torch.maximum(x, y, out=y)
        ctx.save_for_backward(y)
        return y

    @staticmethod
    def backward(ctx, grad: torch.Tensor) -> torch.Tensor:
        (y,) = ctx.saved_tensors
        return grad * torch.clamp(y, max=0).add_(1)


class ELU(nn.Module):
    """nn.ELU with alpha 1, fast on the CPU (module docstring)."""

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if x.device.type != "cpu" or torch.jit.is_tracing() or torch.compiler.is_compiling():
            return F.elu(x)
        return _ELUFunction.apply(x)


def use_fast_elu(module: nn.Module) -> int:
    """Replace, in place, every ``nn.ELU`` with alpha 1 inside `module` by :class:`ELU`;
    returns how many were replaced."""
    count = 0
    # every slot, not named_children(): rsl-rl-lib puts one activation instance in all of an MLP's slots
    for name, child in list(module._modules.items()):
        if child is None:
            continue
        if type(child) is nn.ELU and child.alpha == 1.0:
            setattr(module, name, ELU())
            count += 1
        else:
            count += use_fast_elu(child)
    return count
