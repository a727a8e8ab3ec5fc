"""The tied-std Gaussian inside rsl-rl-lib's own model: an equivariant stochastic policy."""

import pytest
import torch
from rsl_rl.models import MLPModel
from tensordict import TensorDict

from skoop.nn import TiedGaussianDistribution, std_orbits
from skoop.symmetry import C2, K4, Field, Joints, JointSymmetry, ObservationLayout, Polar, Rep, SymmetryError

JOINTS = JointSymmetry.from_names([f"{leg}_{j}" for leg in ("FL", "FR", "RL", "RR") for j in ("hip", "thigh", "calf")])
OBS = ObservationLayout((Field("g", Polar()), Field("q", Joints(JOINTS)))).history(2).rep(C2)
ACT = JOINTS.rep(C2)


def mirror(rep, x):
    return x @ torch.as_tensor(rep.matrix(1), dtype=x.dtype).T


def make_actor(distribution="skoop.nn.distributions:TiedGaussianDistribution", **dist_kw):
    obs = TensorDict({"policy": torch.zeros(4, OBS.dim)}, batch_size=[4])
    return MLPModel(
        obs,
        {"actor": ["policy"]},
        "actor",
        ACT.dim,
        network_cfg={
            "class_name": "skoop.nn:EquivariantNetwork",
            "in_rep": OBS,
            "out_rep": ACT,
            "hidden_dims": [32, 16],
        },
        distribution_cfg={"class_name": distribution, **dist_kw},
    )


def test_orbits_of_the_quadruped_joints():
    assert std_orbits(ACT) == [0, 1, 2, 0, 1, 2, 3, 4, 5, 3, 4, 5]
    assert std_orbits(JOINTS.rep(K4)) == [0, 1, 2] * 4
    with pytest.raises(SymmetryError):
        dense = Rep(C2, {"sagittal": [[0.6, 0.8], [0.8, -0.6]]})
        std_orbits(dense)


@pytest.mark.parametrize("std_type", ["scalar", "log"])
def test_tied_policy_is_equivariant_in_distribution(std_type):
    torch.manual_seed(0)
    actor = make_actor(orbits=std_orbits(ACT), init_std=0.7, std_type=std_type).double()
    name = "std_param" if std_type == "scalar" else "log_std_param"
    assert getattr(actor.distribution, name).shape == (6,)
    with torch.no_grad():  # as after training: different noise per orbit
        getattr(actor.distribution, name).copy_(torch.linspace(0.2, 1.1, 6, dtype=torch.float64))
    x = torch.randn(64, OBS.dim, dtype=torch.float64)
    obs, obs_m = TensorDict({"policy": x}, [64]), TensorDict({"policy": mirror(OBS, x)}, [64])
    a = actor(obs, stochastic_output=True)
    logp = actor.get_output_log_prob(a)
    actor(obs_m, stochastic_output=True)
    torch.testing.assert_close(actor.get_output_log_prob(mirror(ACT, a)), logp, rtol=0, atol=1e-10)
    std = actor.output_std[0]
    torch.testing.assert_close(mirror(ACT, std[None]).abs()[0], std)  # a std moves with its joint, no sign


def test_untied_std_breaks_equivariance():
    """The same check fails for rsl-rl-lib's own Gaussian once its stds differ,
    so the test above is not vacuous."""
    torch.manual_seed(0)
    actor = make_actor("rsl_rl.modules:GaussianDistribution", init_std=0.7).double()
    with torch.no_grad():
        actor.distribution.std_param.copy_(torch.linspace(0.2, 1.1, 12, dtype=torch.float64))
    x = torch.randn(64, OBS.dim, dtype=torch.float64)
    a = actor(TensorDict({"policy": x}, [64]), stochastic_output=True)
    logp = actor.get_output_log_prob(a)
    actor(TensorDict({"policy": mirror(OBS, x)}, [64]), stochastic_output=True)
    assert (actor.get_output_log_prob(mirror(ACT, a)) - logp).abs().max() > 1e-3


def test_bad_orbits_raise():
    with pytest.raises(ValueError, match="one orbit per action"):
        TiedGaussianDistribution(12, [0, 1, 2])
    with pytest.raises(ValueError, match="none missing"):
        TiedGaussianDistribution(3, [0, 2, 2])
