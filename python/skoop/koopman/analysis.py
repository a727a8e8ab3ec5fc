"""Analysis of a trained Koopman model (METHOD.md section 5, paper Tables III-IV).

Spectrum and controllability come from :mod:`skoop._native`; prediction
errors are measured on real trajectory windows (never across an episode
start), in the state's own units, optionally with A replaced, which is how
the invariant-mode ablation works.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import torch

from skoop import _native
from skoop.koopman.model import KoopmanModel
from skoop.koopman.normalizer import RunningNormalizer
from skoop.symmetry import Rep


def windows(
    states: np.ndarray, actions: np.ndarray, episode_starts: np.ndarray, horizon: int
) -> tuple[np.ndarray, np.ndarray]:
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


def mirror_windows(
    states: np.ndarray, actions: np.ndarray, state_rep: Rep, action_rep: Rep, element: int = 1
) -> tuple[np.ndarray, np.ndarray]:
    """The same windows under a group element: the mirrored trajectories."""
    return state_rep.act(element, states), action_rep.act(element, actions)


@dataclass
class PredictionErrors:
    """Mean squared errors over windows. State errors are in the state's own
    units (decoded states denormalised), so that models with different
    normalisers (cDAE and ecDAE, seeds) compare; the latent's in latent units."""

    reconstruction: float  # x vs f^-1(f(x)), over every state of every window
    latent_one_step: float  # f(x_{k+1}) vs A f(x_k) + B u_k
    state_h_step: float  # x_{k+H} vs f^-1(zhat_{k+H})
    state_window: (
        float  # x_t vs f^-1(zhat_t) over t = k..k+H (the training loss's average; t = k is the reconstruction)
    )


@torch.no_grad()
def prediction_errors(
    model: KoopmanModel,
    normalizer: RunningNormalizer,
    states: np.ndarray,
    actions: np.ndarray,
    transition: np.ndarray | None = None,
) -> PredictionErrors:
    """Errors on windows states (N, H+1, d), actions (N, H, m); `transition`
    replaces A (same basis as ``model.matrices()[0]``)."""
    model.eval()
    p = next(model.parameters())
    raw = torch.as_tensor(states, dtype=p.dtype, device=p.device)
    u = torch.as_tensor(actions, dtype=p.dtype, device=p.device)
    z = model.encode(normalizer(raw))
    decoded = lambda latent: normalizer.denormalize(model.decode(latent))  # noqa: E731
    recon = (decoded(z) - raw).square().mean().item()
    step: Callable[[torch.Tensor, torch.Tensor], torch.Tensor] = model.step
    if transition is not None:
        a = torch.as_tensor(transition, dtype=p.dtype, device=p.device)

        def with_transition(zk: torch.Tensor, uk: torch.Tensor) -> torch.Tensor:
            return zk @ a.T + model.control(uk)

        step = with_transition

    latent = (step(z[:, 0], u[:, 0]) - z[:, 1]).square().mean().item()
    rolled = [z[:, 0]]
    for i in range(u.shape[1]):
        rolled.append(step(rolled[-1], u[:, i]))
    state_err = (decoded(torch.stack(rolled, dim=1)) - raw).square()  # (N, H+1, d)
    return PredictionErrors(recon, latent, state_err[:, -1].mean().item(), state_err.mean().item())


@dataclass
class Spectrum:
    eigenvalues: np.ndarray  # complex, for the unit-circle plot
    spectral_radius: float  # |lambda(A)|_max


def spectrum(model: KoopmanModel) -> Spectrum:
    a, _ = model.matrices()
    ev = _native.eigvals(a)
    return Spectrum(ev, float(np.abs(ev).max()))


def controllability(model: KoopmanModel, rtol: float | None = None) -> dict:
    """rank(C) (also as a fraction of n) and kappa(C) for C = [B, AB, ..., A^{n-1}B].

    kappa(C) is infinite when rank(C) < n: the singular values below the
    tolerance are rounding noise (faer gives 0 where LAPACK gives 1e-16), and
    a ratio with them would measure the SVD library. ``cond_rank`` =
    sigma_max / sigma_rank is the conditioning of the controllable part."""
    a, b = model.matrices()
    res = _native.controllability(a, b, rtol)
    n, rank, sv = a.shape[0], res["rank"], np.asarray(res["singular_values"])
    return {
        "rank": rank,
        "rank_fraction": rank / n,
        "cond": res["cond"] if rank == n else math.inf,
        "cond_rank": float(sv[0] / sv[rank - 1]) if rank > 0 else math.nan,
        "tol": res["tol"],
        "singular_values": sv,
    }


@dataclass
class InvariantModeAblation:
    eigenvalue: complex  # the eigenvalue of A closest to |lambda| = 1
    full: float  # H-step state MSE with A (as in PredictionErrors)
    removed: float  # ... with that mode (and its conjugate) removed from A
    only: float  # ... with only that mode kept


def invariant_mode_ablation(
    model: KoopmanModel, normalizer: RunningNormalizer, states: np.ndarray, actions: np.ndarray
) -> InvariantModeAblation:
    a, _ = model.matrices()
    mode = _native.invariant_mode(a)
    err = lambda t: prediction_errors(model, normalizer, states, actions, t).state_h_step  # noqa: E731
    return InvariantModeAblation(mode["eigenvalue"], err(None), err(mode["removed"]), err(mode["only"]))
