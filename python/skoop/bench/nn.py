"""Equivariant networks against plain MLPs of the same widths, in the same run.

The actor and critic of the stand-dance task (141 inputs, hidden [512, 256,
128], 12 actions) at batch 4096: a training step (forward + backward) and a
rollout step (inference). Plain and equivariant runs alternate so machine
load hits both alike. Then skoop's ELU against torch's nn.ELU (see
skoop.nn.activations). Run with ``skoop bench nn``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import torch
from torch import nn

from skoop.bench.common import Result, paired_median_times, stand_dance_reps
from skoop.nn import ELU, EquivariantMLP, InvariantMLP
from skoop.nn.equivariant import plain_mlp


@dataclass(frozen=True)
class Sizes:
    batch: int = 4096
    hidden: tuple[int, ...] = (512, 256, 128)
    frames: int = 3
    repeats: int = 15

    @classmethod
    def quick(cls) -> Sizes:
        return cls(batch=512, hidden=(64, 32), repeats=3)


def run(sizes: Sizes, seed: int = 0, threads: int = 0, progress: Callable[[str], None] = print) -> list[Result]:
    torch.set_num_threads(threads or 1)
    torch.manual_seed(seed)
    obs, act = stand_dance_reps(sizes.frames)
    hidden = sizes.hidden
    x = torch.randn(sizes.batch, obs.dim)
    pairs = {
        "actor": (plain_mlp(obs.dim, act.dim, hidden), EquivariantMLP(obs, act, list(hidden)), "EMLP"),
        "critic": (plain_mlp(obs.dim, 1, hidden), InvariantMLP(obs, list(hidden)), "invariant MLP"),
    }

    def train_step(net: nn.Module) -> Callable[[], None]:
        opt = torch.optim.Adam(net.parameters(), lr=1e-4)

        def step() -> None:
            opt.zero_grad(set_to_none=True)
            net(x).square().mean().backward()
            opt.step()  # so the equivariant weight really is rebuilt each step

        return step

    def rollout_step(net: nn.Module) -> Callable[[], None]:
        def step() -> None:
            with torch.inference_mode():
                net(x)

        return step

    results = []
    for role, (plain, equi, label) in pairs.items():
        for kind, make, goal, limit in [
            ("training step (forward + backward + Adam)", train_step, "<= 1.2x plain", 1.2),
            ("rollout step (inference)", rollout_step, "equal to plain within noise (<= 1.05x)", 1.05),
        ]:
            progress(f"[bench nn] {role} {kind} ...")
            t_plain, t_equi = paired_median_times(make(plain), make(equi), sizes.repeats)
            ratio = t_equi / t_plain
            results.append(
                Result(
                    case=f"{role} {obs.dim}->{list(hidden)}->{act.dim if role == 'actor' else 1}, batch {sizes.batch}, "
                    f"{kind}, {torch.get_num_threads()} thread(s)",
                    time_s=t_equi,
                    baselines_s={"plain MLP": t_plain},
                    goal=goal,
                    metrics={"ratio_to_plain": ratio},
                    met=ratio <= limit,
                    subject=label,
                )
            )
    results.append(_elu(sizes, progress))
    return results


def _elu(sizes: Sizes, progress: Callable[[str], None]) -> Result:
    """skoop's ELU against nn.ELU on the first hidden layer's activations, forward and
    backward: what skoop.nn.activations is for."""
    progress("[bench nn] ELU forward + backward ...")
    x = torch.randn(sizes.batch, sizes.hidden[0])
    grad = torch.randn_like(x)

    def step(act: nn.Module) -> Callable[[], None]:
        leaf = x.clone().requires_grad_()

        def run() -> None:
            act(leaf).backward(grad)

        return run

    t_torch, t_skoop = paired_median_times(step(nn.ELU()), step(ELU()), sizes.repeats)
    ratio = t_skoop / t_torch
    return Result(
        case=f"ELU of ({sizes.batch}, {sizes.hidden[0]}), forward + backward, {torch.get_num_threads()} thread(s)",
        time_s=t_skoop,
        baselines_s={"nn.ELU": t_torch},
        goal="faster than nn.ELU (< 1x)",
        metrics={"ratio_to_nn_elu": ratio},
        met=ratio < 1.0,
        subject="skoop.nn.ELU",
    )
