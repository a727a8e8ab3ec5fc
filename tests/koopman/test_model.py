"""Model structure: initial A, B; forecasting; the ecDAE's symmetry and block structure."""

import numpy as np
import pytest
import torch

from skoop.koopman import KoopmanConfig, build_cdae, build_ecdae, build_model
from skoop.symmetry import C2, K4, JointSymmetry, Rep, SymmetryError

JOINTS = JointSymmetry.from_names([f"{leg}_{j}" for leg in ("FL", "FR", "RL", "RR") for j in ("hip", "thigh", "calf")])
CFG = KoopmanConfig(hidden_dims=(16, 16))


def test_cdae_starts_at_identity_and_zero():
    m = build_cdae(CFG, state_dim=5, action_dim=2)
    a, b = m.matrices()
    np.testing.assert_array_equal(a, np.eye(15))
    np.testing.assert_array_equal(b, np.zeros((15, 2)))
    z = m.encode(torch.randn(7, 5))
    assert z.shape == (7, 15) and torch.all(z[:, 0] == 1.0), "first coordinate is the constant observable"
    assert build_cdae(KoopmanConfig(hidden_dims=(8,), constant_observable=False), 5, 2).encode(
        torch.randn(3, 5)
    ).shape == (3, 15)


def test_forecast_is_the_closed_form_rollout():
    torch.manual_seed(0)
    m = build_cdae(CFG, 3, 2).double()
    with torch.no_grad():
        m.transition.weight.normal_(std=0.3)
        m.control.weight.normal_()
    z0, u = torch.randn(4, 9, dtype=torch.float64), torch.randn(4, 5, 2, dtype=torch.float64)
    a, b = m.matrices()
    zh = m.forecast(z0, u).detach().numpy()
    for h in range(1, 6):  # z_{k+h} = A^h z_k + sum_i A^{h-1-i} B u_{k+i}
        want = z0.numpy() @ np.linalg.matrix_power(a, h).T
        want += sum(u[:, i].numpy() @ (np.linalg.matrix_power(a, h - 1 - i) @ b).T for i in range(h))
        np.testing.assert_allclose(zh[:, h - 1], want, atol=1e-12)


@pytest.mark.parametrize("group", [C2, K4], ids=["C2", "K4"])
def test_ecdae_is_equivariant_with_block_diagonal_a(group):
    torch.manual_seed(0)
    action = JOINTS.rep(group)
    state_rep = JOINTS.rep(group)  # a 12-dim joint state keeps the test small
    m = build_ecdae(KoopmanConfig(kind="ecdae", hidden_dims=(8 * group.order,)), state_rep, action).double()
    lat = m.latent_rep
    assert lat.dim == m.latent_dim == 36
    assert lat.multiplicities == tuple(3 * d for d in state_rep.isotypic.dims)
    with torch.no_grad():
        for p in list(m.transition.parameters()) + list(m.control.parameters()):
            p.normal_()
    a, b = m.matrices()
    # A is block diagonal over the isotypic subspaces of the latent
    for s, sl in enumerate(lat.isotypic.slices):
        off = np.ones(36, bool)
        off[sl] = False
        assert np.all(a[sl][:, off] == 0), f"A couples irrep {s} to others"
    x, u = torch.randn(5, 12, dtype=torch.float64), torch.randn(5, 12, dtype=torch.float64)
    for e in group.elements:
        rx = torch.as_tensor(state_rep.matrix(e))
        ru = torch.as_tensor(action.matrix(e))
        rz = torch.as_tensor(lat.matrix(e))
        torch.testing.assert_close(m.encode(x @ rx.T), m.encode(x) @ rz.T)
        z = m.encode(x)
        torch.testing.assert_close(m.decode(z @ rz.T), m.decode(z) @ rx.T)
        torch.testing.assert_close(m.step(z @ rz.T, u @ ru.T), m.step(z, u) @ rz.T)


def test_build_model_checks_its_inputs():
    with pytest.raises(SymmetryError, match="representations"):
        build_model(KoopmanConfig(kind="ecdae"), 12, 12)
    with pytest.raises(SymmetryError, match="dimension"):
        build_model(KoopmanConfig(kind="ecdae"), 11, 12, JOINTS.rep(C2), JOINTS.rep(C2))
    assert (
        build_model(KoopmanConfig(kind="ecdae", hidden_dims=(8,)), 12, 12, JOINTS.rep(C2), JOINTS.rep(C2)).latent_rep
        is not None
    )
    assert build_model(CFG, 4, 2).latent_rep is None
    with pytest.raises(SymmetryError, match="trivial"):
        sign_only = Rep.signed_perm(C2, {"sagittal": ([0], [-1])})
        build_ecdae(KoopmanConfig(kind="ecdae", hidden_dims=(8,), latent_multiplier=1), sign_only, sign_only)
