import itertools

import numpy as np
import pytest

from skoop.symmetry import C2, K4, Rep, SymmetryError, latent_rep

QUAD = ([3, 4, 5, 0, 1, 2, 9, 10, 11, 6, 7, 8], [-1, 1, 1] * 4)
QUAD_T = ([6, 7, 8, 9, 10, 11, 0, 1, 2, 3, 4, 5], [1, -1, -1] * 4)


def dense_c2(seed=0, d=7):
    """A dense (not signed-permutation) C2 representation: a reflection in a random basis."""
    rng = np.random.default_rng(seed)
    q, _ = np.linalg.qr(rng.standard_normal((d, d)))
    return Rep(C2, {"sagittal": q @ np.diag([1, 1, 1, -1, -1, 1, -1][:d]) @ q.T}, "dense")


def assert_representation(rep):
    g = rep.group
    for a in g.elements:
        m = rep.matrix(a)
        np.testing.assert_allclose(m @ m.T, np.eye(rep.dim), atol=1e-12)
        np.testing.assert_allclose(m @ m, np.eye(rep.dim), atol=1e-12)
    for a, b in itertools.product(g.elements, repeat=2):
        np.testing.assert_allclose(rep.matrix(g.multiply(a, b)), rep.matrix(a) @ rep.matrix(b), atol=1e-12)


REPS = [
    Rep.signed_perm(C2, {"sagittal": QUAD}, "joints"),
    Rep.signed_perm(K4, {"sagittal": QUAD, "transversal": QUAD_T}, "joints K4"),
    Rep.regular(C2, 4),
    Rep.regular(K4, 3),
    Rep.trivial(K4, 2),
    dense_c2(),
    Rep.regular(C2, 2) + dense_c2(1),
    latent_rep(Rep.signed_perm(C2, {"sagittal": QUAD}), 3),
]


@pytest.mark.parametrize("rep", REPS, ids=lambda r: r.name)
def test_every_representation_satisfies_the_axioms(rep):
    assert_representation(rep)
    assert_representation(rep.in_isotypic_basis())


@pytest.mark.parametrize("rep", REPS, ids=lambda r: r.name)
def test_isotypic_basis_diagonalises_every_element(rep):
    iso = rep.isotypic
    q = iso.basis
    np.testing.assert_allclose(q.T @ q, np.eye(rep.dim), atol=1e-10)
    assert iso.dims == rep.multiplicities and sum(iso.dims) == rep.dim
    for e in rep.group.elements:
        chars = np.concatenate(
            [np.full(d, rep.group.character(s, e)) for s, d in zip(rep.group.irreps, iso.dims, strict=True)]
        )
        np.testing.assert_allclose(q.T @ rep.matrix(e) @ q, np.diag(chars), atol=1e-10)
        np.testing.assert_array_equal(rep.in_isotypic_basis().matrix(e), np.diag(chars))


def test_multiplicities_of_known_representations():
    assert Rep.regular(K4, 5).multiplicities == (5, 5, 5, 5)
    # each leg pair spans 3 symmetric + 3 antisymmetric combinations
    assert Rep.signed_perm(C2, {"sagittal": QUAD}).multiplicities == (6, 6)
    assert Rep.trivial(C2, 4).multiplicities == (4, 0)


def test_signed_perm_basis_is_sparse():
    q = Rep.signed_perm(C2, {"sagittal": QUAD}).isotypic.basis
    assert set(np.round(np.abs(q[q != 0]), 12)) == {round(1 / np.sqrt(2), 12)}


def test_act_matches_the_matrix():
    rep = REPS[1]
    x = np.random.default_rng(0).standard_normal((5, 12))
    for e in K4.elements:
        np.testing.assert_allclose(rep.act(e, x), x @ rep.matrix(e).T, atol=1e-14)


def test_latent_rep_layout():
    lat = latent_rep(Rep.signed_perm(C2, {"sagittal": QUAD}), 3)
    assert lat.dim == 36
    np.testing.assert_array_equal(np.diag(lat.matrix(1)), [1.0] * 18 + [-1.0] * 18)


@pytest.mark.parametrize(
    "make, match",
    [
        (lambda: Rep(C2, {"sagittal": 2 * np.eye(2)}), "orthogonal"),
        (lambda: Rep(C2, {"sagittal": np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]])}), "twice"),
        (
            lambda: Rep(K4, {"sagittal": np.diag([1.0, -1.0]), "transversal": np.array([[0.0, 1.0], [1.0, 0.0]])}),
            "commute",
        ),
        (lambda: Rep(C2, {"transversal": np.eye(2)}), "needs matrices"),
        (lambda: Rep(K4, {"sagittal": np.eye(2), "transversal": np.eye(3)}), "differ in size"),
        (lambda: Rep(C2, {"sagittal": np.full((2, 2), np.nan)}), "NaN"),
        (lambda: Rep.signed_perm(C2, {"sagittal": ([0, 0], [1, 1])}), "signed permutation"),
        (lambda: Rep.regular(C2, 0), "copy"),
        (lambda: latent_rep(Rep.trivial(C2), 0), "multiplier"),
        (lambda: Rep.trivial(C2) + Rep.trivial(K4), "different groups"),
    ],
)
def test_wrong_declarations_raise(make, match):
    with pytest.raises(SymmetryError, match=match):
        make()
