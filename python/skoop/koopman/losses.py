"""The three Koopman losses over windows of one trajectory (paper Eq. 6-7).

For a window (x_k .. x_{k+H}, u_k .. u_{k+H-1}) with z_t = f(x_t) and
zhat_t rolled out from zhat_k = z_k by A, B (never re-encoded), each loss is
averaged over the window's H+1 states, as METHOD.md and the reference code
have it (so the t = k terms count: 0 for L_lp, the reconstruction for L_sp):

    L_sr = mean_{t=k..k+H}  || x_t - f^-1(z_t) ||
    L_lp = mean_{t=k..k+H}  || z_t - zhat_t ||
    L_sp = mean_{t=k..k+H}  || x_t - f^-1(zhat_t) ||

with ||.|| squared (paper) or not (reference code). Values are per window,
so the replay can set one priority per sample.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from skoop.koopman.config import LossConfig
from skoop.koopman.model import KoopmanModel


@dataclass
class WindowLosses:
    reconstruction: torch.Tensor  # (B,) L_sr
    latent_prediction: torch.Tensor  # (B,) L_lp
    state_prediction: torch.Tensor  # (B,) L_sp
    total: torch.Tensor  # (B,) weighted sum


def _norm(err: torch.Tensor, kind: str) -> torch.Tensor:
    sq = err.square().sum(-1)
    return sq if kind == "squared" else torch.sqrt(sq + 1e-12)


def window_losses(model: KoopmanModel, states: torch.Tensor, actions: torch.Tensor, cfg: LossConfig) -> WindowLosses:
    """states (B, H+1, d) normalised, actions (B, H, m) -> per-window losses."""
    z = model.encode(states)  # (B, H+1, n)
    zhat = torch.cat([z[:, :1], model.forecast(z[:, 0], actions)], dim=1)  # (B, H+1, n)
    sr = _norm(states - model.decode(z), cfg.norm).mean(-1)
    lp = _norm(z - zhat, cfg.norm).mean(-1)
    sp = _norm(states - model.decode(zhat), cfg.norm).mean(-1)
    return WindowLosses(sr, lp, sp, cfg.w_sr * sr + cfg.w_lp * lp + cfg.w_sp * sp)
