"""Analysis against direct computations with an all-linear model."""

import numpy as np
import pytest

from skoop import _native
from skoop.koopman import RunningNormalizer, controllability, invariant_mode_ablation, prediction_errors, spectrum, windows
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


def test_prediction_errors_match_the_linear_algebra():
    model = linear_model()
    norm = RunningNormalizer(3)
    rng = np.random.default_rng(2)
    x, u = rng.standard_normal((8, 4, 3)), rng.standard_normal((8, 3, 2))
    e, d, a, b = (m.weight.detach().numpy() for m in (model.encoder, model.decoder, model.transition, model.control))
    got = prediction_errors(model, norm, x, u)
    z = x @ e.T
    assert got.reconstruction == pytest.approx(((z @ d.T - x) ** 2).mean())
    assert got.latent_one_step == pytest.approx(((z[:, 0] @ a.T + u[:, 0] @ b.T - z[:, 1]) ** 2).mean())
    zh = z[:, 0]
    for i in range(3):
        zh = zh @ a.T + u[:, i] @ b.T
    assert got.state_h_step == pytest.approx(((zh @ d.T - x[:, -1]) ** 2).mean())


def test_invariant_mode_ablation_uses_the_split_of_a():
    model = linear_model(1)
    norm = RunningNormalizer(3)
    rng = np.random.default_rng(3)
    x, u = rng.standard_normal((8, 4, 3)), rng.standard_normal((8, 3, 2))
    a, _ = model.matrices()
    split = _native.invariant_mode(a)
    res = invariant_mode_ablation(model, norm, x, u)
    assert res.eigenvalue == split["eigenvalue"]
    assert res.full == pytest.approx(prediction_errors(model, norm, x, u).state_h_step)
    assert res.removed == pytest.approx(prediction_errors(model, norm, x, u, split["removed"]).state_h_step)
    assert res.only == pytest.approx(prediction_errors(model, norm, x, u, split["only"]).state_h_step)
    assert res.removed != res.full


def test_spectrum_and_controllability_read_the_models_matrices():
    model = linear_model(2)
    a, b = model.matrices()
    sp = spectrum(model)
    assert sp.spectral_radius == pytest.approx(np.abs(np.linalg.eigvals(a)).max())
    c = controllability(model)
    blocks = [b]
    for _ in range(3):
        blocks.append(a @ blocks[-1])
    assert c["rank"] == np.linalg.matrix_rank(np.hstack(blocks)) and c["rank_fraction"] == c["rank"] / 4
