"""Cross-check against escnn: our equivariant linear layers span exactly the
space of escnn's for the same representations (equal dimension, and each
side's weights lie in the other's span).

escnn needs numpy<2 and a hand-picked install, so it lives in its own
environment: ``scripts/escnn-oracle`` builds it and runs this file there (CI
does). In the main environment this module is skipped with that pointer;
with SKOOP_REQUIRE_ESCNN=1 a missing escnn is an error instead.
"""

import os

import numpy as np
import pytest

try:
    import escnn  # noqa: F401
    from escnn import group as egroup
    from escnn import gspaces
    from escnn import nn as enn
except ImportError:
    if os.environ.get("SKOOP_REQUIRE_ESCNN"):
        raise
    pytest.skip("escnn is not installed here; run scripts/escnn-oracle", allow_module_level=True)

import torch

from skoop.nn import EquivariantLinear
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
    VelocityCommand,
    latent_rep,
)

JOINTS = JointSymmetry.from_names([f"{leg}_{j}" for leg in ("FL", "FR", "RL", "RR") for j in ("hip", "thigh", "calf")])


class EscnnGroup:
    """escnn's version of one of our groups: C2 is cyclic_group(2); K4 is the
    dihedral group D2, our generators mapped to two of its involutions."""

    def __init__(self, group):
        self.ours = group
        if group is C2:
            self.g = egroup.cyclic_group(2)
            images = [self.g.element(1)]
        else:
            self.g = egroup.dihedral_group(2)
            flip, rot = self.g.element((1, 0)), self.g.element((0, 1))
            images = [flip, flip @ rot]
        self.gspace = gspaces.no_base_space(self.g)
        # escnn irrep whose character matches each of ours
        self.irrep_ids = {}
        for irrep in self.g.irreps():
            signs = tuple(int(np.sign(irrep(h)[0, 0])) for h in images)
            for s in group.irreps:
                if signs == tuple(group.character(s, 1 << i) for i in range(len(group.generators))):
                    self.irrep_ids[s] = irrep.id

    def rep(self, rep: Rep):
        """rho = Q diag(chi) Q^T, which is how escnn builds a representation from irreps."""
        iso = rep.isotypic
        irreps = [self.irrep_ids[s] for s, d in zip(self.ours.irreps, iso.dims, strict=True) for _ in range(d)]
        return egroup.Representation(self.g, f"r{id(rep)}", irreps, iso.basis, supported_nonlinearities=[])

    def field(self, rep: Rep):
        return enn.FieldType(self.gspace, [self.rep(rep)])


def span_residual(basis: np.ndarray, w: np.ndarray) -> float:
    """Relative distance of w from the span of the flattened basis matrices."""
    a = basis.reshape(len(basis), -1).T
    coef, *_ = np.linalg.lstsq(a, w.reshape(-1), rcond=None)
    return float(np.linalg.norm(a @ coef - w.reshape(-1)) / np.linalg.norm(w))


def pairs(group):
    j = Joints(JOINTS)
    fields = [Field("g", Polar()), Field("cmd", VelocityCommand()), Field("q", j)]
    if group is C2:
        fields.append(Field("clock", Named(("RL", "RR"))))
    obs = ObservationLayout(tuple(fields)).rep(group)
    act = JOINTS.rep(group)
    reg_a, reg_b = Rep.regular(group, 3), Rep.regular(group, 2)
    lat = latent_rep(act, 2)
    return {
        "obs -> regular": (obs, reg_a),
        "regular -> regular": (reg_a, reg_b),
        "regular -> joints": (reg_b, act),
        "regular -> trivial": (reg_b, Rep.trivial(group)),
        "latent -> latent (A)": (lat, lat),
        "joints -> latent (B)": (act, lat),
    }


@pytest.mark.parametrize("group", [C2, K4], ids=["C2", "K4"])
def test_our_layers_span_escnns_space(group):
    eg = EscnnGroup(group)
    assert len(eg.irrep_ids) == group.order
    for name, (rin, rout) in pairs(group).items():
        ours = EquivariantLinear(rin, rout).double()
        theirs = enn.Linear(eg.field(rin), eg.field(rout), bias=True)
        dim = theirs.basisexpansion.dimension()
        assert ours.num_free_parameters == dim, name
        eye = torch.eye(dim)
        basis = torch.stack([theirs.basisexpansion(eye[k]).reshape(rout.dim, rin.dim) for k in range(dim)])
        basis = basis.detach().double().numpy()
        with torch.no_grad():
            for p in ours.parameters():
                p.normal_()
        w_ours, b_ours = (t.detach().numpy() for t in ours.build())
        assert span_residual(basis, w_ours) < 1e-9, f"{name}: our weight leaves escnn's space"
        w_theirs = np.tensordot(np.random.default_rng(0).standard_normal(dim), basis, axes=1)
        ours.set_weight(w_theirs)
        np.testing.assert_allclose(ours.build()[0].detach().numpy(), w_theirs, atol=1e-10, err_msg=name)
        # biases: the same number of free entries, and ours inside escnn's bias space
        their_bias = 0 if theirs.bias is None else theirs.bias.numel()
        assert (0 if ours.bias_free is None else ours.bias_free.numel()) == their_bias, name
        if their_bias:
            expansion = theirs.bias_expansion.detach().double().numpy()
            assert span_residual(expansion.T[:, :, None], b_ours[:, None]) < 1e-9, name
