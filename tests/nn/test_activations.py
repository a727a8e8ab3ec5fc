"""skoop.nn.activations: the CPU-fast ELU is nn.ELU's function, and every network skoop
trains or evaluates uses it."""

import pytest
import torch
from rsl_rl.models import MLPModel
from torch import nn
from torch.nn import functional as F

from skoop.nn import ELU, export_plain, use_fast_elu
from skoop.rl.export import load_actor
from skoop.rl.train import build, train
from tests.rl.test_train import tiny


def test_values_and_gradients_are_elu_to_a_rounding():
    x = torch.cat([torch.randn(4096) * 3, torch.tensor([0.0, -0.0, 1e-30, -1e-30, -80.0, 80.0, -1e-4, 1e-4])])
    a, b = x.clone().requires_grad_(), x.clone().requires_grad_()
    ya, yb = F.elu(a), ELU()(b)
    g = torch.randn_like(x)
    ya.backward(g)
    yb.backward(g)
    torch.testing.assert_close(yb, ya, rtol=0, atol=1.2e-7)
    torch.testing.assert_close(b.grad, a.grad, rtol=0, atol=5e-7)
    assert torch.isfinite(yb).all() and torch.isfinite(b.grad).all()


def test_float64_gradient_is_exact():
    x = (torch.randn(64, dtype=torch.float64) * 2).requires_grad_()
    assert torch.autograd.gradcheck(ELU(), (x,))
    torch.testing.assert_close(ELU()(x), F.elu(x), rtol=0, atol=1e-15)


def test_inference_and_no_grad_give_the_same_values():
    x = torch.randn(32, 16)
    with torch.inference_mode():
        y = ELU()(x)
    with torch.no_grad():
        z = ELU()(x)
    assert torch.equal(y, z)


def test_use_fast_elu_swaps_only_alpha_one_elus():
    shared = nn.ELU()  # rsl-rl-lib puts one instance in every slot of an MLP
    inner = nn.Sequential(nn.Linear(8, 8), shared, nn.Linear(8, 8), shared)
    net = nn.Sequential(nn.Linear(4, 8), nn.ELU(), inner, nn.ELU(alpha=0.5), nn.Tanh())
    x = torch.randn(10, 4)
    before = net(x)
    assert use_fast_elu(net) == 3
    kinds = [type(m) for m in list(net) + list(inner)]
    assert kinds == [nn.Linear, ELU, nn.Sequential, nn.ELU, nn.Tanh, nn.Linear, ELU, nn.Linear, ELU]
    torch.testing.assert_close(net(x), before, rtol=0, atol=1e-6)
    assert use_fast_elu(net) == 0


def test_export_plain_gives_back_nn_elu():
    net = nn.Sequential(nn.Linear(3, 5), ELU(), nn.Linear(5, 1))
    plain = export_plain(net)
    assert [type(m) for m in plain] == [nn.Linear, nn.ELU, nn.Linear]
    assert isinstance(net[1], ELU), "export must not modify the original"


@pytest.mark.parametrize("algo", ["ppo", "skoop"])
def test_trained_and_evaluated_networks_hold_no_nn_elu(tmp_path, algo):
    runner = build(tiny("stand-dance", algo), tmp_path / "built")
    modules = [runner.alg.actor, runner.alg.critic]
    if runner.alg.koopman is not None:
        modules.append(runner.alg.koopman.model)
    for module in modules:
        kinds = {type(m) for m in module.modules()}
        assert ELU in kinds and nn.ELU not in kinds, type(module).__name__
    cfg = tiny("stand-dance", algo, "iterations=1", run_dir=tmp_path / "run")
    assert train(cfg) == 0
    actor, _, _ = load_actor(tmp_path / "run")
    kinds = {type(m) for m in actor.modules()}
    assert isinstance(actor, MLPModel) and ELU in kinds and nn.ELU not in kinds
