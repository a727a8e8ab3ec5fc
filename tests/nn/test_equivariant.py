"""Equivariant networks: exact symmetry, completeness, caching, export."""

import numpy as np
import onnx
import pytest
import torch
from torch import nn

from skoop.nn import EquivariantLinear, EquivariantMLP, InvariantMLP, export_plain
from skoop.symmetry import (
    C2,
    K4,
    Field,
    Joints,
    JointSymmetry,
    Named,
    ObservationLayout,
    Polar,
    Rep,
    SymmetryError,
    VelocityCommand,
    latent_rep,
)

JOINTS = JointSymmetry.from_names([f"{leg}_{j}" for leg in ("FL", "FR", "RL", "RR") for j in ("hip", "thigh", "calf")])


def stand_obs(group):
    j = Joints(JOINTS)
    fields = [Field("g", Polar()), Field("cmd", VelocityCommand()), Field("q", j), Field("a", j)]
    if group is C2:
        fields.append(Field("clock", Named(("RL", "RR"))))
    return ObservationLayout(tuple(fields)).history(3).rep(group)


def networks(group):
    obs, act = stand_obs(group), JOINTS.rep(group)
    lat = latent_rep(stand_obs(group), 2)
    h = [8 * group.order, 4 * group.order]
    return {
        "actor (EMLP)": (EquivariantMLP(obs, act, h), obs, act),
        "critic (invariant)": (InvariantMLP(obs, h), obs, Rep.trivial(group)),
        "A (isotypic blocks)": (EquivariantLinear(lat, lat, bias=False), lat, lat),
        "B (actions -> latent)": (EquivariantLinear(act, lat, bias=False), act, lat),
        "encoder (dense input rep)": (EquivariantMLP(dense_version(obs), lat, h), dense_version(obs), lat),
    }


def dense_version(rep):
    """The same representation in a random orthonormal basis: not a signed permutation."""
    q, _ = np.linalg.qr(np.random.default_rng(0).standard_normal((rep.dim, rep.dim)))
    return Rep(rep.group, {g: q @ rep.matrix(rep.group.element(g)) @ q.T for g in rep.group.generators}, "dense obs")


def act(rep, e, x):
    return x @ torch.as_tensor(rep.matrix(e), dtype=x.dtype).T


def max_equivariance_error(net, rin, rout, x):
    y = net(x)
    worst = 0.0
    for e in rin.group.elements:
        err = (net(act(rin, e, x)) - act(rout, e, y)).abs().max() / y.abs().max().clamp_min(1e-12)
        worst = max(worst, err.item())
    return worst


@pytest.mark.parametrize("group", [C2, K4], ids=["C2", "K4"])
@pytest.mark.parametrize("dtype, tol", [(torch.float64, 1e-12), (torch.float32, 1e-5)])
def test_every_network_kind_is_exactly_equivariant_before_and_after_training(group, dtype, tol):
    torch.manual_seed(0)
    for name, (net, rin, rout) in networks(group).items():
        net = net.to(dtype)
        x = torch.randn(32, rin.dim, dtype=dtype)
        assert max_equivariance_error(net, rin, rout, x) < tol, name
        opt = torch.optim.Adam(net.parameters(), lr=1e-2)
        target = torch.randn(32, rout.dim, dtype=dtype)  # not equivariant: training must not break symmetry
        for _ in range(5):
            opt.zero_grad()
            (net(x) - target).square().mean().backward()
            opt.step()
        with torch.no_grad():  # the cached weight path, as in rollouts
            assert max_equivariance_error(net, rin, rout, x) < tol, f"{name} after training"
        assert max_equivariance_error(net, rin, rout, x) < tol, f"{name} after training (grad path)"


def test_a_self_mirrored_state_gives_a_mirrored_action_and_any_value():
    obs, act_rep = stand_obs(C2), JOINTS.rep(C2)
    for seed in range(3):
        torch.manual_seed(seed)
        actor, critic = EquivariantMLP(obs, act_rep, [64, 32]).double(), InvariantMLP(obs, [64, 32]).double()
        x = torch.randn(16, obs.dim, dtype=torch.float64)
        x_sym = (x + act(obs, 1, x)) / 2  # g x_sym = x_sym
        a = actor(x_sym)
        torch.testing.assert_close(act(act_rep, 1, a), a, rtol=0, atol=1e-12)
        torch.testing.assert_close(critic(act(obs, 1, x)), critic(x), rtol=0, atol=1e-12)


def hom_dimension(rin, rout):
    """dim Hom_G(rin, rout) from characters: sum over irreps of m_in * m_out."""
    return sum(a * b for a, b in zip(rin.multiplicities, rout.multiplicities, strict=True))


@pytest.mark.parametrize("group", [C2, K4], ids=["C2", "K4"])
def test_layers_span_exactly_the_equivariant_maps(group):
    obs, act_rep = stand_obs(group), JOINTS.rep(group)
    reg = Rep.regular(group, 3)
    lat = latent_rep(act_rep, 2)
    rng = np.random.default_rng(1)
    for rin, rout in [
        (obs, reg),
        (reg, reg),
        (reg, act_rep),
        (reg, Rep.trivial(group)),
        (lat, lat),
        (act_rep, lat),
        (dense_version(obs), reg),
    ]:
        layer = EquivariantLinear(rin, rout, bias=False).double()
        assert layer.num_free_parameters == hom_dimension(rin, rout)
        # Reynolds average of a random matrix: an arbitrary equivariant map
        w = rng.standard_normal((rout.dim, rin.dim))
        w = sum(rout.matrix(e).T @ w @ rin.matrix(e) for e in group.elements) / group.order
        layer.set_weight(w)
        np.testing.assert_allclose(layer.build()[0].detach().numpy(), w, atol=1e-12)


def test_bias_is_invariant():
    reg, act_rep = Rep.regular(C2, 4), JOINTS.rep(C2)
    for rin, rout in [(act_rep, reg), (reg, act_rep), (act_rep, act_rep)]:
        layer = EquivariantLinear(rin, rout).double()
        with torch.no_grad():
            for p in layer.parameters():
                p.normal_()
        b = layer.build()[1]
        torch.testing.assert_close(act(rout, 1, b[None])[0], b)


def test_weight_is_built_once_per_update_and_cached_in_rollouts(monkeypatch):
    layer = EquivariantLinear(stand_obs(C2), Rep.regular(C2, 8))
    calls = []
    real = EquivariantLinear.build
    monkeypatch.setattr(EquivariantLinear, "build", lambda self: calls.append(1) or real(self))
    x = torch.randn(4, layer.in_features)
    with torch.inference_mode():
        for _ in range(10):
            layer(x)
    assert len(calls) == 1
    opt = torch.optim.SGD(layer.parameters(), lr=0.1)
    layer(x).sum().backward()
    opt.step()
    assert len(calls) == 2
    with torch.no_grad():
        y1 = layer(x)
        layer(x)
    assert len(calls) == 3, "the optimizer step must invalidate the cache"
    layer.load_state_dict({k: torch.zeros_like(v) for k, v in layer.state_dict().items()})
    with torch.no_grad():
        y2 = layer(x)
    assert len(calls) == 4 and not torch.equal(y1, y2) and torch.all(y2 == 0)


def test_export_gives_a_plain_module_with_the_same_outputs():
    obs, act_rep = stand_obs(C2), JOINTS.rep(C2)
    container = nn.ModuleDict({"actor": EquivariantMLP(obs, act_rep, [32, 16]), "critic": InvariantMLP(obs, [32])})
    plain = export_plain(container)
    assert not any(isinstance(m, (EquivariantLinear, EquivariantMLP)) for m in plain.modules())
    assert {type(m) for m in plain.modules()} <= {nn.ModuleDict, nn.Sequential, nn.Linear, nn.ELU}
    x = torch.randn(20, obs.dim)
    for key in container:
        # nn.ELU against skoop's ELU: the same function to a float rounding (test_activations)
        torch.testing.assert_close(plain[key](x), container[key](x), rtol=0, atol=1e-6)
    assert isinstance(container["actor"][0], EquivariantLinear), "export must not modify the original"


def test_onnx_graph_has_no_symmetry_code(tmp_path):
    actor = EquivariantMLP(stand_obs(C2), JOINTS.rep(C2), [32, 16])
    path = tmp_path / "actor.onnx"
    torch.onnx.export(export_plain(actor), (torch.randn(1, actor.in_rep.dim),), str(path), opset_version=18)
    ops = {node.op_type for node in onnx.load(str(path)).graph.node}
    assert ops <= {"Gemm", "Elu", "MatMul", "Add"}, ops


@pytest.mark.parametrize(
    "make, match",
    [
        (lambda: EquivariantMLP(stand_obs(C2), JOINTS.rep(C2), [63]), "multiples"),
        (lambda: EquivariantMLP(stand_obs(C2), JOINTS.rep(C2), [64], activation="softmax"), "activation"),
        (lambda: EquivariantLinear(stand_obs(C2), JOINTS.rep(K4)), "different groups"),
    ],
)
def test_bad_construction_raises(make, match):
    with pytest.raises((SymmetryError, ValueError), match=match):
        make()


def test_set_weight_checks_the_shape():
    layer = EquivariantLinear(JOINTS.rep(C2), JOINTS.rep(C2))
    with pytest.raises(ValueError, match="shape"):
        layer.set_weight(np.eye(11))
