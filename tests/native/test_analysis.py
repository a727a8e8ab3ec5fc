"""Koopman-model analysis against numpy.linalg references."""

import numpy as np
import pytest

from skoop import _native
from skoop._native import NumericalError


def random_model(n, m, seed, radius=1.0):
    rng = np.random.default_rng(seed)
    q, _ = np.linalg.qr(rng.standard_normal((n, n)))
    a = (q * rng.uniform(0.3, radius, n)) @ q.T + 0.05 * rng.standard_normal((n, n)) / np.sqrt(n)
    return a, rng.standard_normal((n, m)) / np.sqrt(n)


def sort_complex(z):
    return z[np.lexsort((np.round(z.imag, 9), np.round(z.real, 9)))]


def numpy_controllability(a, b):
    blocks = [b]
    for _ in range(a.shape[0] - 1):
        blocks.append(a @ blocks[-1])
    return np.hstack(blocks)


@pytest.mark.parametrize("n", [1, 5, 64, 141])
def test_eigvals_match_numpy(n):
    a, _ = random_model(n, 1, seed=n)
    ours, ref = _native.eigvals(a), np.linalg.eigvals(a)
    assert ours.dtype == np.complex128 and ours.shape == (n,)
    np.testing.assert_allclose(sort_complex(ours), sort_complex(ref), atol=1e-9)
    assert _native.spectral_radius(a) == pytest.approx(np.abs(ref).max(), rel=1e-10)


def test_float32_matrices_are_widened():
    a, _ = random_model(10, 1, seed=0)
    a32 = a.astype(np.float32)
    np.testing.assert_allclose(
        sort_complex(_native.eigvals(a32)), sort_complex(np.linalg.eigvals(a32.astype(np.float64))), atol=1e-9
    )


@pytest.mark.parametrize("n, m", [(3, 1), (40, 4), (141, 12), (256, 24)])
def test_controllability_matches_numpy(n, m):
    a, b = random_model(n, m, seed=n + m)
    res = _native.controllability(a, b)
    c = numpy_controllability(a, b)
    assert res["matrix"].shape == (n, n * m)
    scale = np.abs(c).max(axis=0, keepdims=True)  # compare each column relative to its size
    np.testing.assert_allclose(res["matrix"] / scale, c / scale, atol=1e-9)
    sv = np.linalg.svd(c, compute_uv=False)
    np.testing.assert_allclose(res["singular_values"], sv, rtol=1e-7, atol=sv[0] * 1e-13)
    assert res["rank"] == np.linalg.matrix_rank(c)
    assert res["tol"] == pytest.approx(sv[0] * max(c.shape) * np.finfo(float).eps, rel=1e-7)
    if res["rank"] == n:
        assert res["cond"] == pytest.approx(sv[0] / sv[-1], rel=1e-5)


def test_rank_with_explicit_rtol_and_an_uncontrollable_block():
    rng = np.random.default_rng(7)
    # the input only reaches the first 4 of 6 states
    a = np.zeros((6, 6))
    a[:4, :4] = rng.standard_normal((4, 4)) * 0.4
    a[4:, 4:] = np.diag([0.9, 0.5])
    b = np.zeros((6, 2))
    b[:4] = rng.standard_normal((4, 2))
    res = _native.controllability(a, b)
    assert res["rank"] == 4 == np.linalg.matrix_rank(numpy_controllability(a, b))
    assert res["cond"] == np.inf
    for rtol in [1e-2, 1e-6, 0.5]:
        r = _native.controllability(a, b, rtol=rtol)
        sv = r["singular_values"]
        assert r["tol"] == rtol * sv[0]
        assert r["rank"] == np.linalg.matrix_rank(numpy_controllability(a, b), tol=rtol * sv[0])


def numpy_mode_split(a):
    lam, v = np.linalg.eig(a)
    i = np.argmin(np.abs(np.abs(lam) - 1))
    w = np.linalg.inv(v)
    keep = [i]
    if abs(lam[i].imag) > 1e-12:
        keep.append(int(np.argmin(np.abs(lam - lam[i].conj()) + (np.arange(len(lam)) == i))))
    only = sum(lam[k] * np.outer(v[:, k], w[k]) for k in keep).real
    return lam[i], only


@pytest.mark.parametrize("seed", range(4))
def test_invariant_mode_matches_numpy_eig(seed):
    a, _ = random_model(30, 1, seed=seed, radius=1.02)
    res = _native.invariant_mode(a)
    lam, only = numpy_mode_split(a)
    assert abs(abs(res["eigenvalue"]) - abs(lam)) < 1e-9
    assert res["eigenvalue"] == pytest.approx(_native.eigvals(a)[res["index"]])
    np.testing.assert_allclose(res["only"], only, atol=1e-8)
    np.testing.assert_allclose(res["only"] + res["removed"], a, atol=1e-12)
    # spectra: `only` keeps the mode (and its conjugate), `removed` keeps the rest
    k = 1 if res["partner"] is None else 2
    only_ev = np.linalg.eigvals(res["only"])
    assert np.sum(np.abs(only_ev) > 1e-8) == k
    rem = np.sort(np.abs(np.linalg.eigvals(res["removed"])))
    full = np.sort(np.abs(np.linalg.eigvals(a)))
    assert np.sum(rem < 1e-8) == k
    mask = np.ones(len(full), bool)
    for _ in range(k):  # drop the chosen mode's |lambda| from the full spectrum
        mask[np.where(mask & np.isclose(full, abs(lam), atol=1e-9))[0][0]] = False
    np.testing.assert_allclose(rem[k:], full[mask], atol=1e-7)


def test_invariant_mode_of_a_complex_pair():
    th = 0.4
    rot = 0.999 * np.array([[np.cos(th), -np.sin(th)], [np.sin(th), np.cos(th)]])
    a = np.block([[rot, np.zeros((2, 1))], [np.zeros((1, 2)), np.array([[0.2]])]])
    res = _native.invariant_mode(a)
    assert res["partner"] is not None
    np.testing.assert_allclose(res["only"][:2, :2], rot, atol=1e-12)
    np.testing.assert_allclose(res["removed"], np.diag([0.0, 0.0, 0.2]), atol=1e-12)


def test_invariant_mode_of_a_pair_just_off_the_real_axis():
    a = np.array([[1.0, 1e-13], [-1e-13, 1.0]])  # normal, eigenvalues 1 +- 1e-13 i
    res = _native.invariant_mode(a)
    assert res["partner"] is not None
    np.testing.assert_allclose(res["only"], a, atol=1e-12)
    np.testing.assert_allclose(res["removed"], 0.0, atol=1e-12)


def test_subnormal_matrices_have_eigenvalues():
    np.testing.assert_allclose(sort_complex(_native.eigvals(np.diag([1e-310, 2e-310]))), [1e-310, 2e-310], rtol=1e-12)


@pytest.mark.parametrize(
    "call, error",
    [
        (lambda: _native.eigvals(np.ones((2, 3))), ValueError),
        (lambda: _native.eigvals(np.ones(3)), ValueError),
        (lambda: _native.eigvals(np.zeros((0, 0))), ValueError),
        (lambda: _native.eigvals(np.array([[np.nan]])), ValueError),
        (lambda: _native.eigvals(np.eye(2, dtype=complex)), TypeError),
        (lambda: _native.controllability(np.eye(3), np.ones((2, 1))), ValueError),
        (lambda: _native.controllability(np.eye(3), np.ones((3, 0))), ValueError),
        (lambda: _native.controllability(np.eye(3), np.full((3, 1), np.inf)), ValueError),
        (lambda: _native.controllability(np.eye(3), np.ones((3, 1)), rtol=-1.0), ValueError),
        (lambda: _native.controllability(1e4 * np.eye(150), np.ones((150, 1))), NumericalError),
        (lambda: _native.invariant_mode(np.array([[1.0, 1.0], [0.0, 1.0]])), NumericalError),
        (lambda: _native.spectral_radius(np.ones((1, 2))), ValueError),
    ],
)
def test_bad_input_raises(call, error):
    with pytest.raises(error):
        call()


def test_overflow_message_names_the_power():
    with pytest.raises(NumericalError, match=r"A\^\d+ B overflowed"):
        _native.controllability(1e4 * np.eye(150), np.ones((150, 1)))


@pytest.mark.parametrize("scale", [1e-300, 1e-150, 1e150, 1e300])
def test_eigvals_at_extreme_scales_match_numpy(scale):
    a, _ = random_model(20, 1, seed=3)
    ours = _native.eigvals(a * scale)
    np.testing.assert_allclose(sort_complex(ours / scale), sort_complex(np.linalg.eigvals(a)), atol=1e-9)


def test_subnormal_controllability_keeps_its_singular_values():
    """The SVD runs on a power-of-two-scaled copy: a subnormal B is not flushed to rank 0."""
    b = np.array([[2.2250738585072014e-309], [0.0]])
    a = np.array([[0.0, 0.0], [1.0, 0.0]])
    res = _native.controllability(a, b)
    c = np.hstack([b, a @ b])
    sv = np.linalg.svd(c, compute_uv=False)
    np.testing.assert_array_equal(res["singular_values"], sv)
    assert res["rank"] == np.linalg.matrix_rank(c) == 2


def test_default_rank_tolerance_of_a_huge_matrix_is_finite():
    """numpy's tolerance smax * max(shape) * eps, multiplied so that it cannot overflow."""
    b = np.array([[0.0], [0.0], [5.992310449541053e307]])
    res = _native.controllability(np.zeros((3, 3)), b)
    assert res["tol"] == pytest.approx(5.992310449541053e307 * (3 * np.finfo(float).eps))
    assert res["rank"] == 1


def test_singular_values_beyond_float64_are_an_error():
    """sqrt(3) x 1.1e308 has no float64: refuse instead of reporting inf."""
    a = np.zeros((3, 3))
    a[1, 1] = 1.0
    b = np.zeros((3, 1))
    b[1, 0] = 1.1e308
    with pytest.raises(_native.NumericalError, match="exceeds float64's range"):
        _native.controllability(a, b)


@pytest.mark.parametrize("call", [_native.eigvals, _native.spectral_radius, _native.invariant_mode])
def test_eigenvalues_that_overflow_when_unscaled_are_an_error(call):
    """+-1.797e308 lie within a rounding of f64::MAX: refuse rather than return -inf."""
    a = np.array([[0.0, 1.7976931348623155e308], [1.7976931348623157e308, 0.0]])
    with pytest.raises(_native.NumericalError, match="exceeds float64's range"):
        call(a)
