"""Analysis against direct computations with an all-linear model."""

import numpy as np
import pytest
import torch

from skoop import _native
from skoop.koopman import (
    RunningNormalizer,
    controllability,
    invariant_mode_ablation,
    prediction_errors,
    spectrum,
    windows,
)

from .test_losses import linear_model


def test_windows_stay_inside_episodes():
    t = 30
    states = np.stack([np.arange(t), np.cumsum(np.arange(t) % 7 == 0)], 1).astype(float)  # [time, episode]
    starts = np.arange(t) % 7 == 0
    wx, wu = windows(states, np.arange(t)[:, None].astype(float), starts, horizon=3)
    assert np.all(wx[:, :, 1] == wx[:, :1, 1])
    np.testing.assert_array_equal(wu[:, :, 0], wx[:, :3, 0])
    assert len(wx) == 16  # episodes of 7 states give 4 windows each; the last (2 states) none
    with pytest.raises(ValueError, match="no window"):
        windows(states[:3], np.zeros((3, 1)), np.ones(3, bool), 3)


def fitted_normalizer(seed=0):
    """A normaliser far from the identity: mean about 3, std about 2."""
    norm = RunningNormalizer(3)
    norm.update(np.random.default_rng(seed).normal(3.0, 2.0, (400, 3)))
    mean, std = (t.numpy() for t in norm.statistics())
    assert np.all(np.abs(mean - 3) < 0.5) and np.all(np.abs(std - 2) < 0.5)
    return norm, mean, std


def numpy_rollout(model, norm_stats, x, u, a=None):
    """z = E (x - mu) / sigma, rolled by A (or `a`) and B; returns the encoded
    states, the rolled latents (t = k..k+H) and the decoder in state units."""
    mean, std = norm_stats
    e, d, a_model, b = (
        m.weight.detach().numpy() for m in (model.encoder, model.decoder, model.transition, model.control)
    )
    a = a_model if a is None else a
    z = ((x - mean) / std) @ e.T
    rolled = [z[:, 0]]
    for i in range(u.shape[1]):
        rolled.append(rolled[-1] @ a.T + u[:, i] @ b.T)
    decode = lambda latent: (latent @ d.T) * std + mean  # noqa: E731
    return z, np.stack(rolled, 1), decode


def test_prediction_errors_match_the_linear_algebra_in_state_units():
    model = linear_model()
    norm, mean, std = fitted_normalizer()
    rng = np.random.default_rng(2)
    x, u = rng.normal(3.0, 2.0, (8, 4, 3)), rng.standard_normal((8, 3, 2))
    a, b = model.transition.weight.detach().numpy(), model.control.weight.detach().numpy()
    got = prediction_errors(model, norm, x, u)
    z, rolled, decode = numpy_rollout(model, (mean, std), x, u)
    assert got.reconstruction == pytest.approx(((decode(z) - x) ** 2).mean())
    assert got.latent_one_step == pytest.approx(((z[:, 0] @ a.T + u[:, 0] @ b.T - z[:, 1]) ** 2).mean())
    assert got.state_h_step == pytest.approx(((decode(rolled[:, -1]) - x[:, -1]) ** 2).mean())
    assert got.state_window == pytest.approx(((decode(rolled) - x) ** 2).mean())
    assert got.state_window != pytest.approx(got.state_h_step)


def test_invariant_mode_ablation_uses_the_split_of_a():
    model = linear_model(1)
    norm, mean, std = fitted_normalizer(1)
    rng = np.random.default_rng(3)
    x, u = rng.normal(3.0, 2.0, (8, 4, 3)), rng.standard_normal((8, 3, 2))
    a, _ = model.matrices()
    split = _native.invariant_mode(a)
    res = invariant_mode_ablation(model, norm, x, u)
    assert res.eigenvalue == split["eigenvalue"]
    # replacing A by itself changes nothing
    assert prediction_errors(model, norm, x, u, a).state_h_step == pytest.approx(res.full)
    for got, replaced in ((res.full, a), (res.removed, split["removed"]), (res.only, split["only"])):
        _, rolled, decode = numpy_rollout(model, (mean, std), x, u, replaced)
        assert got == pytest.approx(((decode(rolled[:, -1]) - x[:, -1]) ** 2).mean())
    assert res.removed != pytest.approx(res.full)


def test_spectrum_and_controllability_read_the_models_matrices():
    model = linear_model(2)
    a, b = model.matrices()
    sp = spectrum(model)
    assert sp.spectral_radius == pytest.approx(np.abs(np.linalg.eigvals(a)).max())
    c = controllability(model)
    blocks = [b]
    for _ in range(3):
        blocks.append(a @ blocks[-1])
    cmat = np.hstack(blocks)
    assert c["rank"] == np.linalg.matrix_rank(cmat) == 4 and c["rank_fraction"] == 1.0
    sv = np.linalg.svd(cmat, compute_uv=False)
    assert c["cond"] == pytest.approx(sv[0] / sv[-1]) and c["cond_rank"] == pytest.approx(c["cond"])


def test_an_uncontrollable_mode_makes_kappa_infinite():
    model = linear_model(2)
    with torch.no_grad():  # the last latent coordinate evolves alone and no input reaches it
        model.transition.weight[3, :3] = 0.0
        model.transition.weight[:3, 3] = 0.0
        model.control.weight[3] = 0.0
    a, b = model.matrices()
    c = controllability(model)
    cmat = np.hstack([np.linalg.matrix_power(a, k) @ b for k in range(4)])
    sv = np.linalg.svd(cmat, compute_uv=False)
    assert c["rank"] == 3 and c["rank_fraction"] == 0.75
    assert c["cond"] == np.inf and c["cond_rank"] == pytest.approx(sv[0] / sv[2])
