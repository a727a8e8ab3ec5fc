"""Analysis of a trained Koopman model (METHOD.md section 5, paper Tables III-IV).

Spectrum and controllability come from :mod:`skoop._native`; prediction
errors are measured on real trajectory windows (never across an episode
start), in the normalised state space, optionally with A replaced, which is
how the invariant-mode ablation works.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from skoop import _native
from skoop.koopman.model import KoopmanModel
from skoop.koopman.normalizer import RunningNormalizer
from skoop.symmetry import Rep


def windows(states: np.ndarray, actions: np.ndarray, episode_starts: np.ndarray, horizon: int) -> tuple[np.ndarray, np.ndarray]:
    """All (H+1)-state windows of one recorded trajectory that stay inside an
    episode: states (T, d), actions (T, m) taken in them, episode_starts (T,)."""
    t = len(states)
    if actions.shape[0] != t or episode_starts.shape != (t,):
        raise ValueError("states, actions and episode_starts must have the same length")
    episode = np.cumsum(episode_starts)
    starts = [k for k in range(t - horizon) if episode[k + horizon] == episode[k]]
    if not starts:
        raise ValueError(f"no window of {horizon + 1} states lies inside one episode")
    idx = np.asarray(starts)[:, None] + np.arange(horizon + 1)
    return states[idx], actions[idx[:, :-1]]


def mirror_windows(states: np.ndarray, actions: np.ndarray, state_rep: Rep, action_rep: Rep, element: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """The same windows under a group element: the mirrored trajectories."""
    return state_rep.act(element, states), action_rep.act(element, actions)


@dataclass
class PredictionErrors:
    reconstruction: float  # MSE of x vs f^-1(f(x)), over every state of every window
    latent_one_step: float  # MSE of f(x_{k+1}) vs A f(x_k) + B u_k
    state_h_step: float  # MSE of x_{k+H} vs f^-1(zhat_{k+H})


@torch.no_grad()
def prediction_errors(
    model: KoopmanModel,
    normalizer: RunningNormalizer,
    states: np.ndarray,
    actions: np.ndarray,
    transition: np.ndarray | None = None,
) -> PredictionErrors:
    """Errors on windows states (N, H+1, d), actions (N, H, m), in normalised
    units; `transition` replaces A (same basis as ``model.matrices()[0]``)."""
    model.eval()
    p = next(model.parameters())
    x = normalizer(torch.as_tensor(states, dtype=p.dtype, device=p.device))
    u = torch.as_tensor(actions, dtype=p.dtype, device=p.device)
    z = model.encode(x)
    recon = (model.decode(z) - x).square().mean().item()
    if transition is None:
        step = model.step
    else:
        a = torch.as_tensor(transition, dtype=p.dtype, device=p.device)

        def step(zk: torch.Tensor, uk: torch.Tensor) -> torch.Tensor:
            return zk @ a.T + model.control(uk)

    latent = (step(z[:, 0], u[:, 0]) - z[:, 1]).square().mean().item()
    zh = z[:, 0]
    for i in range(u.shape[1]):
        zh = step(zh, u[:, i])
    state = (model.decode(zh) - x[:, -1]).square().mean().item()
    return PredictionErrors(recon, latent, state)


@dataclass
class Spectrum:
    eigenvalues: np.ndarray  # complex, for the unit-circle plot
    spectral_radius: float  # |lambda(A)|_max


def spectrum(model: KoopmanModel) -> Spectrum:
    a, _ = model.matrices()
    ev = _native.eigvals(a)
    return Spectrum(ev, float(np.abs(ev).max()))


def controllability(model: KoopmanModel, rtol: float | None = None) -> dict:
    """rank(C) (also as a fraction of n) and kappa(C) for C = [B, AB, ..., A^{n-1}B]."""
    a, b = model.matrices()
    res = _native.controllability(a, b, rtol)
    return {"rank": res["rank"], "rank_fraction": res["rank"] / a.shape[0], "cond": res["cond"], "tol": res["tol"], "singular_values": res["singular_values"]}


@dataclass
class InvariantModeAblation:
    eigenvalue: complex  # the eigenvalue of A closest to |lambda| = 1
    full: float  # H-step state MSE with A
    removed: float  # ... with that mode (and its conjugate) removed from A
    only: float  # ... with only that mode kept


def invariant_mode_ablation(model: KoopmanModel, normalizer: RunningNormalizer, states: np.ndarray, actions: np.ndarray) -> InvariantModeAblation:
    a, _ = model.matrices()
    mode = _native.invariant_mode(a)
    err = lambda t: prediction_errors(model, normalizer, states, actions, t).state_h_step  # noqa: E731
    return InvariantModeAblation(mode["eigenvalue"], err(None), err(mode["removed"]), err(mode["only"]))
