"""The three losses against a direct computation with an all-linear model."""

import math

import numpy as np
import pytest
import torch
from torch import nn

from skoop.koopman import KoopmanModel, LossConfig, window_losses


def linear_model(seed=0):
    g = torch.Generator().manual_seed(seed)
    enc, dec, a, b = (
        nn.Linear(3, 4, bias=False),
        nn.Linear(4, 3, bias=False),
        nn.Linear(4, 4, bias=False),
        nn.Linear(2, 4, bias=False),
    )
    with torch.no_grad():
        for layer in (enc, dec, a, b):
            layer.weight.copy_(torch.randn(layer.weight.shape, generator=g, dtype=torch.float64) * 0.5)
    return KoopmanModel(enc.double(), dec.double(), a.double(), b.double(), latent_dim=4, constant_observable=False)


def reference(model, x, u, squared, w):
    """Eq. 6-7 written out with numpy for linear maps E, D, A, B."""
    e, d, a, b = (m.weight.detach().numpy() for m in (model.encoder, model.decoder, model.transition, model.control))
    norm = (lambda v: (v**2).sum(-1)) if squared else (lambda v: np.sqrt((v**2).sum(-1) + 1e-12))
    z = x @ e.T
    sr = norm(x - z @ d.T).mean(-1)
    zh = z[:, 0]  # the rollout starts at the encoded first state: t = k counts too
    lp, sp = [norm(z[:, 0] - zh)], [norm(x[:, 0] - zh @ d.T)]
    for i in range(u.shape[1]):
        zh = zh @ a.T + u[:, i] @ b.T
        lp.append(norm(z[:, i + 1] - zh))
        sp.append(norm(x[:, i + 1] - zh @ d.T))
    lp, sp = np.mean(lp, 0), np.mean(sp, 0)
    return sr, lp, sp, w[0] * sr + w[1] * lp + w[2] * sp


@pytest.mark.parametrize("cfg", [LossConfig(), LossConfig(w_sr=0.5, w_lp=2.0, w_sp=0.1), LossConfig.reference_code()])
def test_losses_match_the_equations(cfg):
    model = linear_model()
    rng = np.random.default_rng(0)
    x, u = rng.standard_normal((6, 5, 3)), rng.standard_normal((6, 4, 2))
    got = window_losses(model, torch.as_tensor(x), torch.as_tensor(u), cfg)
    want = reference(model, x, u, cfg.norm == "squared", (cfg.w_sr, cfg.w_lp, cfg.w_sp))
    for g, w in zip((got.reconstruction, got.latent_prediction, got.state_prediction, got.total), want, strict=True):
        assert g.shape == (6,)
        np.testing.assert_allclose(g.detach().numpy(), w, rtol=1e-10)


def test_reference_code_preset():
    ref = LossConfig.reference_code()
    assert ref.norm == "l2" and ref.w_lp == pytest.approx(0.1 * math.sqrt(3)) and (ref.w_sr, ref.w_sp) == (1.0, 1.0)
    assert LossConfig().norm == "squared" and (LossConfig().w_lp, LossConfig().w_sr, LossConfig().w_sp) == (
        1.0,
        1.0,
        1.0,
    )
