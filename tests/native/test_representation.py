"""Representation against numpy: gathers, dense products, composition."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from skoop._native import Representation

QUAD_PERM = np.array([3, 4, 5, 0, 1, 2, 9, 10, 11, 6, 7, 8])
QUAD_SIGNS = np.tile([-1.0, 1.0, 1.0], 4)


def signed_matrix(perm, signs):
    m = np.zeros((len(perm), len(perm)))
    m[np.arange(len(perm)), perm] = signs
    return m


def rotation(theta):
    return np.array([[np.cos(theta), -np.sin(theta)], [np.sin(theta), np.cos(theta)]])


@st.composite
def signed_perms(draw):
    d = draw(st.integers(1, 60))
    perm = np.array(draw(st.permutations(range(d))), dtype=np.int64)
    signs = np.array(draw(st.lists(st.sampled_from([-1.0, 1.0]), min_size=d, max_size=d)))
    return perm, signs


@settings(max_examples=60, deadline=None)
@given(signed_perms(), st.integers(0, 40), st.sampled_from([np.float32, np.float64]))
def test_signed_perm_is_gather_times_sign(ps, rows, dtype):
    perm, signs = ps
    rep = Representation.signed_perm(perm, signs)
    x = np.random.default_rng(rows).standard_normal((rows, len(perm))).astype(dtype)
    out = rep.apply(x)
    assert out.dtype == dtype and out.shape == x.shape
    np.testing.assert_array_equal(out, x[:, perm] * signs.astype(dtype))
    np.testing.assert_array_equal(rep.matrix(), signed_matrix(perm, signs))
    assert rep.is_signed_permutation
    np.testing.assert_array_equal(rep.perm, perm)


def test_large_batches_split_over_threads_give_the_same_answer():
    rep = Representation.signed_perm(QUAD_PERM, QUAD_SIGNS)
    x = np.random.default_rng(0).standard_normal((300_001, 12), dtype=np.float32)
    np.testing.assert_array_equal(rep.apply(x), x[:, QUAD_PERM] * QUAD_SIGNS.astype(np.float32))
    dense = Representation(np.kron(np.eye(6), rotation(0.3)))
    assert not dense.is_signed_permutation
    np.testing.assert_allclose(dense.apply(x), x @ dense.matrix().T.astype(np.float32), rtol=1e-5, atol=1e-6)


@pytest.mark.parametrize("shape", [(12,), (0, 12), (2, 3, 12), (5, 1, 1, 12)])
def test_any_leading_shape(shape):
    rep = Representation.signed_perm(QUAD_PERM, QUAD_SIGNS)
    x = np.random.default_rng(1).standard_normal(shape)
    np.testing.assert_array_equal(rep.apply(x), x[..., QUAD_PERM] * QUAD_SIGNS)


def test_non_contiguous_input():
    rep = Representation.signed_perm(QUAD_PERM, QUAD_SIGNS)
    big = np.random.default_rng(2).standard_normal((40, 24))
    for x in [big[:, ::2], big[::3, :12], np.asfortranarray(big[:, :12])]:
        np.testing.assert_array_equal(rep.apply(x), x[:, QUAD_PERM] * QUAD_SIGNS)


def test_dense_matrix_matches_numpy_product():
    rng = np.random.default_rng(3)
    m = rng.standard_normal((7, 7))
    x = rng.standard_normal((100, 7))
    rep = Representation(m)
    np.testing.assert_allclose(rep.apply(x), x @ m.T, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(rep.apply(x.astype(np.float32)), (x @ m.T).astype(np.float32), rtol=1e-4, atol=1e-5)


def test_signed_permutation_is_detected_from_its_matrix():
    m = signed_matrix(QUAD_PERM, QUAD_SIGNS)
    rep = Representation(m)
    assert rep.is_signed_permutation
    np.testing.assert_array_equal(rep.perm, QUAD_PERM)
    np.testing.assert_array_equal(rep.signs, QUAD_SIGNS)
    assert Representation(m.astype(np.float32)).is_signed_permutation
    almost = m.copy()
    almost[0, 3] = -0.999
    assert not Representation(almost).is_signed_permutation
    assert Representation(almost).perm is None


def test_compose_and_direct_sum_match_matrix_algebra():
    rng = np.random.default_rng(4)
    a = Representation.signed_perm(QUAD_PERM, QUAD_SIGNS)
    b = Representation.signed_perm(rng.permutation(12), rng.choice([-1.0, 1.0], 12))
    c = Representation(rng.standard_normal((12, 12)))
    for p, q in [(a, b), (b, a), (a, c), (c, b)]:
        np.testing.assert_allclose(p.compose(q).matrix(), p.matrix() @ q.matrix(), atol=1e-12)
    assert a.compose(b).is_signed_permutation
    np.testing.assert_array_equal(a.compose(a).matrix(), np.eye(12))
    r = Representation(rotation(0.7))
    for p, q in [(a, b), (a, r), (r, a)]:
        s = p.direct_sum(q)
        expected = np.block([[p.matrix(), np.zeros((p.dim, q.dim))], [np.zeros((q.dim, p.dim)), q.matrix()]])
        np.testing.assert_array_equal(s.matrix(), expected)
    assert a.direct_sum(b).is_signed_permutation and not a.direct_sum(r).is_signed_permutation


def test_pickle_and_deepcopy_round_trip():
    import copy
    import pickle

    for rep in [Representation.signed_perm(QUAD_PERM, QUAD_SIGNS), Representation(rotation(0.4))]:
        for clone in [pickle.loads(pickle.dumps(rep)), copy.deepcopy(rep)]:
            np.testing.assert_array_equal(clone.matrix(), rep.matrix())
            assert clone.is_signed_permutation == rep.is_signed_permutation


def test_is_orthogonal():
    assert Representation.signed_perm(QUAD_PERM, QUAD_SIGNS).is_orthogonal()
    assert Representation(rotation(1.1)).is_orthogonal()
    assert not Representation(1.01 * rotation(1.1)).is_orthogonal()
    assert Representation(1.01 * rotation(1.1)).is_orthogonal(atol=0.05)


@pytest.mark.parametrize("atol", [float("nan"), -1.0, float("inf")])
def test_is_orthogonal_refuses_a_meaningless_tolerance(atol):
    # NaN and -1 used to return True (issue 19)
    with pytest.raises(ValueError, match="atol must be a finite number >= 0"):
        Representation(1.01 * rotation(1.1)).is_orthogonal(atol=atol)


def test_apply_into_writes_out():
    rep = Representation.signed_perm(QUAD_PERM, QUAD_SIGNS)
    x = np.random.default_rng(5).standard_normal((9, 12), dtype=np.float32)
    out = np.empty_like(x)
    assert rep.apply_into(x, out) is None
    np.testing.assert_array_equal(out, rep.apply(x))


@pytest.mark.parametrize(
    "out, error",
    [
        (np.empty((9, 12), np.float64), TypeError),
        (np.empty((9, 11), np.float32), ValueError),
        (np.empty((12, 9), np.float32).T, ValueError),
        (np.empty((9, 24), np.float32)[:, ::2], ValueError),
    ],
)
def test_apply_into_rejects_bad_out(out, error):
    rep = Representation.signed_perm(QUAD_PERM, QUAD_SIGNS)
    with pytest.raises(error):
        rep.apply_into(np.zeros((9, 12), np.float32), out)


def test_apply_into_rejects_aliasing_and_read_only_out():
    rep = Representation.signed_perm(QUAD_PERM, QUAD_SIGNS)
    x = np.zeros((3, 12), np.float32)
    with pytest.raises(ValueError):
        rep.apply_into(x, x)
    with pytest.raises(ValueError):
        rep.apply_into(x[:, :], x)  # a view of the same memory
    ro = np.zeros((3, 12), np.float32)
    ro.flags.writeable = False
    with pytest.raises(ValueError):
        rep.apply_into(x, ro)


@pytest.mark.parametrize(
    "rep", [Representation.signed_perm(QUAD_PERM, QUAD_SIGNS), Representation(np.kron(np.eye(6), rotation(0.2)))]
)
@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
@pytest.mark.parametrize("rows", [3, 50_000])
def test_non_finite_input_raises(rep, bad, rows):
    x = np.ones((rows, 12), np.float32)
    x[rows // 2, 5] = bad
    with pytest.raises(ValueError, match="NaN or infinity"):
        rep.apply(x)


@pytest.mark.parametrize(
    "make, error, match",
    [
        (lambda: Representation.signed_perm(np.array([0, 0]), np.ones(2)), ValueError, "twice"),
        (lambda: Representation.signed_perm(np.array([0, 2]), np.ones(2)), IndexError, "perm"),
        (lambda: Representation.signed_perm(np.array([0, 1]), np.array([1.0, 0.5])), ValueError, r"\+1 or -1"),
        (lambda: Representation.signed_perm(np.array([0, 1]), np.ones(3)), ValueError, "signs"),
        (lambda: Representation.signed_perm(np.array([0.0, 1.0]), np.ones(2)), TypeError, "perm.*int64"),
        (lambda: Representation.signed_perm(np.array([], np.int64), np.ones(0)), ValueError, "empty"),
        (lambda: Representation(np.ones((2, 3))), ValueError, "square"),
        (lambda: Representation(np.ones(4)), ValueError, "matrix"),
        (lambda: Representation(np.array([[np.nan]])), ValueError, "non-finite"),
        (lambda: Representation(np.eye(2, dtype=complex)), TypeError, "matrix.*complex"),
        (lambda: Representation("eye"), TypeError, "matrix must be real numbers"),
    ],
)
def test_bad_construction_raises(make, error, match):
    with pytest.raises(error, match=match):
        make()


def test_bad_apply_raises():
    rep = Representation.signed_perm(QUAD_PERM, QUAD_SIGNS)
    with pytest.raises(ValueError, match=r"\(\.\.\., 12\)"):
        rep.apply(np.zeros((3, 11)))
    with pytest.raises(TypeError, match="float32 or float64"):
        rep.apply(np.zeros((3, 12), np.int64))
    with pytest.raises(TypeError):
        rep.apply([0.0] * 12)
    with pytest.raises(ValueError, match="dimension"):
        rep.compose(Representation(np.eye(3)))


def test_a_huge_signed_permutation_never_forms_its_matrix():
    d = 2**21
    rep = Representation.signed_perm(np.arange(d)[::-1].copy(), np.ones(d))
    x = np.arange(2.0 * d).reshape(2, d)
    np.testing.assert_array_equal(rep.apply(x), x[:, ::-1])
    assert rep.compose(rep).direct_sum(rep).dim == 2 * d
    import pickle

    assert pickle.loads(pickle.dumps(rep)).is_signed_permutation
    with pytest.raises(ValueError, match="allocate"):
        rep.direct_sum(rep).matrix()


def test_concurrent_use_of_one_array_raises_instead_of_panicking():
    """apply_into releases the GIL while it writes `out`; another thread reading
    `out` at that moment must get a ValueError, never a Rust panic. Either side
    can lose the race (the writer too, while the reader holds its borrow), so
    both sides' errors count, and neither thread stops at one."""
    import threading

    rep = Representation.signed_perm(QUAD_PERM, QUAD_SIGNS)
    x = np.ones((400_000, 12), np.float32)
    out = np.empty_like(x)
    errors, panics, stop = set(), [], threading.Event()  # the distinct messages

    def guarded(call):
        try:
            call()
        except ValueError as e:
            errors.add(str(e))
        except BaseException as e:  # a PanicException derives from BaseException
            panics.append(e)
            stop.set()

    def writer():
        while not stop.is_set():
            guarded(lambda: rep.apply_into(x, out))

    t = threading.Thread(target=writer)
    t.start()
    try:
        for _ in range(200):
            if stop.is_set():
                break
            guarded(lambda: rep.apply(out))
    finally:
        stop.set()
        t.join()
    assert not panics, f"{type(panics[0]).__name__}: {panics[0]}"
    assert errors, "the threads never collided, so the race was not exercised"
    assert all("cannot be read" in e or "cannot be written" in e for e in errors), errors


def test_apply_into_refuses_an_out_that_overlaps_x():
    rep = Representation.signed_perm(np.array([1, 0]), np.array([1.0, 1.0]))
    buffer = bytearray(32)
    x = np.frombuffer(buffer, dtype=np.float64).reshape(2, 2)
    out = np.frombuffer(buffer, dtype=np.float64).reshape(2, 2)  # another view of the same memory
    with pytest.raises(ValueError, match="overlap"):
        rep.apply_into(x, out)


def test_apply_returns_a_plain_array_for_a_masked_one():
    rep = Representation.signed_perm(np.array([1, 0]), np.array([1.0, 1.0]))
    got = rep.apply(np.ma.array([[1.0, 2.0]], mask=[[True, False]]))
    assert type(got) is np.ndarray
    np.testing.assert_array_equal(got, [[2.0, 1.0]])
