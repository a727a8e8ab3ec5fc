"""Small inputs take whatever numpy users pass (lists, tuples, narrower
dtypes, the other byte order) as long as no value changes on the way to
int64/float64; lossy input is refused naming the argument; the large per-step
arrays stay zero-copy and their messages say what to pass."""

import numpy as np
import pytest

from skoop import _native
from skoop._native import Representation, SequenceReplay, SumTree

QUAD_PERM = np.array([3, 4, 5, 0, 1, 2, 9, 10, 11, 6, 7, 8], dtype=np.int64)
QUAD_SIGNS = np.tile([-1.0, 1.0, 1.0], 4)
# dyadic values: exact in float16, float32 and float64
DENSE = np.array([[0.5, 0.25, 0.0], [0.0, 0.75, -0.5], [0.125, 0.0, 0.5]])
WHOLE = np.array([[2.0, 1.0, 0.0], [0.0, 1.0, 3.0], [1.0, 0.0, 1.0]])
B_DENSE = np.array([[1.0, 0.5], [0.0, -0.25], [2.0, 1.0]])


def nested_tuple(x):
    return tuple(nested_tuple(v) for v in x) if isinstance(x, list) else x


# Each form holds the same values as the int64 / float64 array it is made from.
INT_FORMS = {
    "list": lambda a: a.tolist(),
    "tuple": lambda a: nested_tuple(a.tolist()),
    "int32": lambda a: a.astype(np.int32),
    "int8": lambda a: a.astype(np.int8),
    "uint8": lambda a: a.astype(np.uint8),
    "uint64": lambda a: a.astype(np.uint64),
    "big-endian int64": lambda a: a.astype(">i8"),
}
FLOAT_FORMS = {
    "list": lambda a: a.tolist(),
    "tuple": lambda a: nested_tuple(a.tolist()),
    "float32": lambda a: a.astype(np.float32),
    "float16": lambda a: a.astype(np.float16),
    "big-endian float64": lambda a: a.astype(">f8"),
}
# for arrays of whole numbers: integers convert to float64 exactly too
WHOLE_FORMS = FLOAT_FORMS | {
    "list of ints": lambda a: a.astype(np.int64).tolist(),
    "int64": lambda a: a.astype(np.int64),
    "int8": lambda a: a.astype(np.int8),
    "big-endian int32": lambda a: a.astype(">i4"),
}


def assert_same(x, y):
    assert type(x) is type(y)
    if isinstance(x, dict):
        assert x.keys() == y.keys()
        for key in x:
            assert_same(x[key], y[key])
    elif isinstance(x, np.ndarray):
        assert x.dtype == y.dtype
        np.testing.assert_array_equal(x, y)
    else:
        assert x == y


def assert_same_rep(got, want):
    assert got.is_signed_permutation == want.is_signed_permutation
    assert_same(got.matrix(), want.matrix())
    if want.is_signed_permutation:
        assert_same(got.perm, want.perm)
        assert_same(got.signs, want.signs)


def test_the_issue_example_takes_plain_lists():
    got = Representation.signed_perm([3, 4, 5, 0, 1, 2, 9, 10, 11, 6, 7, 8], [-1.0, 1.0, 1.0] * 4)
    assert_same_rep(got, Representation.signed_perm(QUAD_PERM, QUAD_SIGNS))


@pytest.mark.parametrize("form", INT_FORMS.values(), ids=INT_FORMS.keys())
def test_signed_perm_takes_any_integer_form_of_perm(form):
    want = Representation.signed_perm(QUAD_PERM, QUAD_SIGNS)
    assert_same_rep(Representation.signed_perm(form(QUAD_PERM), QUAD_SIGNS), want)


@pytest.mark.parametrize("form", WHOLE_FORMS.values(), ids=WHOLE_FORMS.keys())
def test_signed_perm_takes_any_exact_form_of_signs(form):
    want = Representation.signed_perm(QUAD_PERM, QUAD_SIGNS)
    assert_same_rep(Representation.signed_perm(QUAD_PERM, form(QUAD_SIGNS)), want)


@pytest.mark.parametrize("form", WHOLE_FORMS.values(), ids=WHOLE_FORMS.keys())
def test_representation_matrix_takes_any_exact_form(form):
    signed = np.zeros((12, 12))
    signed[np.arange(12), QUAD_PERM] = QUAD_SIGNS
    for m in [signed, WHOLE]:
        assert_same_rep(Representation(form(m)), Representation(m))


@pytest.mark.parametrize("form", FLOAT_FORMS.values(), ids=FLOAT_FORMS.keys())
def test_representation_matrix_takes_any_exact_float_form(form):
    assert_same_rep(Representation(form(DENSE)), Representation(DENSE))


ANALYSIS = {
    "eigvals": lambda a, b: _native.eigvals(a),
    "spectral_radius": lambda a, b: _native.spectral_radius(a),
    "invariant_mode": lambda a, b: _native.invariant_mode(a),
    "controllability": lambda a, b: _native.controllability(a, b),
    "controllability rtol": lambda a, b: _native.controllability(a, b, rtol=1e-3),
}


@pytest.mark.parametrize("call", ANALYSIS.values(), ids=ANALYSIS.keys())
@pytest.mark.parametrize("form", WHOLE_FORMS.values(), ids=WHOLE_FORMS.keys())
def test_analysis_takes_any_exact_form_of_a_and_b(call, form):
    b_whole = 4 * B_DENSE
    want = call(WHOLE, b_whole)
    assert_same(call(form(WHOLE), b_whole), want)
    assert_same(call(WHOLE, form(b_whole)), want)
    assert_same(call(form(WHOLE), form(b_whole)), want)
    if form in FLOAT_FORMS.values():
        assert_same(call(form(DENSE), form(B_DENSE)), call(DENSE, B_DENSE))


def filled_tree():
    tree = SumTree(100)
    tree.update(np.arange(100, dtype=np.int64), np.arange(100, dtype=np.float64) / 4)
    return tree


INDICES = np.array([3, 99, 0, 3, 57], dtype=np.int64)
PRIORITIES = np.array([0.5, 2.0, 0.25, 8.0, 0.0])


@pytest.mark.parametrize("form", INT_FORMS.values(), ids=INT_FORMS.keys())
def test_sumtree_takes_any_integer_form_of_indices(form):
    want, got = filled_tree(), filled_tree()
    want.update(INDICES, PRIORITIES)
    got.update(form(INDICES), PRIORITIES)
    assert_same(got.leaves(), want.leaves())
    assert_same(got.get(form(INDICES)), want.get(INDICES))


@pytest.mark.parametrize("form", WHOLE_FORMS.values(), ids=WHOLE_FORMS.keys())
def test_sumtree_takes_any_exact_form_of_priorities_and_prefix_sums(form):
    values = [np.array([7.0, 1.0, 0.0, 3.0, 12.0])] + ([PRIORITIES] if form in FLOAT_FORMS.values() else [])
    for p in values:
        want, got = filled_tree(), filled_tree()
        want.update(INDICES, p)
        got.update(INDICES, form(p))
        assert_same(got.leaves(), want.leaves())
    tree = filled_tree()
    u = np.array([0.0, 1.0, 17.0, 60.0, 127.0])  # whole, within int8
    assert_same(tree.find(form(u)), tree.find(u))


def replay_with_windows():
    buf = SequenceReplay(capacity=40, num_envs=4, state_dim=3, action_dim=2, horizon=2)
    rng = np.random.default_rng(0)
    for step in range(7):
        buf.add(
            rng.standard_normal((4, 3), dtype=np.float32),
            rng.standard_normal((4, 2), dtype=np.float32),
            np.full(4, step == 0),
        )
    return buf


@pytest.mark.parametrize("form", INT_FORMS.values(), ids=INT_FORMS.keys())
def test_update_priorities_takes_any_integer_form_of_ids(form):
    want, got = replay_with_windows(), replay_with_windows()
    ids = want.sample(6, 0.4, 0)["ids"]
    assert ids.dtype == np.int64 and ids.max() < 128  # every form can hold them
    losses = np.array([0.5, 1.0, 2.0, 0.25, 4.0, 0.0])
    assert got.update_priorities(form(ids), losses) == want.update_priorities(ids, losses)
    assert_same(got.state_dict()["priorities"], want.state_dict()["priorities"])


@pytest.mark.parametrize("form", WHOLE_FORMS.values(), ids=WHOLE_FORMS.keys())
def test_update_priorities_takes_any_exact_form_of_losses(form):
    want, got = replay_with_windows(), replay_with_windows()
    ids = want.sample(6, 0.4, 0)["ids"]
    losses = np.array([1.0, 3.0, 0.0, 2.0, 7.0, 1.0])
    assert got.update_priorities(ids, form(losses)) == want.update_priorities(ids, losses)
    assert_same(got.state_dict()["priorities"], want.state_dict()["priorities"])


def sp(perm, signs):
    return lambda: Representation.signed_perm(perm, signs)


@pytest.mark.parametrize(
    "call, error, match",
    [
        (sp([0.5, 1.0], [1.0, 1.0]), TypeError, r"perm must be integers.*int64.*got list.*float64"),
        (
            sp(np.array([0.0, 1.0]), np.ones(2)),
            TypeError,
            r"perm must be integers.*int64.*got a numpy array of dtype float64",
        ),
        (sp([True, False], [1.0, 1.0]), TypeError, r"perm must be integers.*bool.*mask"),
        (sp(np.array([0, 2**63], np.uint64), np.ones(2)), ValueError, r"perm element 1 = 9223372036854775808 .*int64"),
        (sp([0, 2**64], np.ones(2)), TypeError, r"perm must be integers.*dtype object"),
        (sp([[0, 1], [2]], np.ones(2)), ValueError, r"perm cannot be converted to a numpy array.*inhomogeneous"),
        (sp(None, np.ones(2)), TypeError, r"perm must be integers.*NoneType"),
        (sp([0, 1], ["1", "1"]), TypeError, r"signs must be real numbers.*float64.*<U1"),
        (sp([0, 1], [1, 1j]), TypeError, r"signs must be real numbers.*complex"),
        (sp([0, 1], [1.0, None]), TypeError, r"signs must be real numbers.*object"),
        (sp([0, 1], [True, True]), TypeError, r"signs must be real numbers.*bool"),
        (sp([0, 1], [1.0, 0.5]), ValueError, r"\+1 or -1"),  # the core's checks stay
        (sp([0, 2], [1.0, 1.0]), IndexError, "perm"),
        (lambda: Representation([[2**53 + 1]]), ValueError, r"matrix element 0 = 9007199254740993 .*float64"),
        (
            lambda: Representation(np.array([[1, 0], [0, 2**63 - 1]])),
            ValueError,
            r"matrix element 3 = 9223372036854775807",
        ),
        (lambda: Representation([[True]]), TypeError, r"matrix must be real numbers.*bool"),
        (lambda: Representation([[np.nan]]), ValueError, "non-finite"),
        (lambda: Representation([[1.0, 2.0], [3.0]]), ValueError, "matrix cannot be converted"),
        (lambda: _native.eigvals([[1 + 1j]]), TypeError, r"A must be real numbers.*complex128"),
        (lambda: _native.spectral_radius("12"), TypeError, r"A must be real numbers.*str"),
        (
            lambda: _native.invariant_mode(np.full((1, 1), 2**64 - 1, np.uint64)),
            ValueError,
            r"A element 0 = 18446744073709551615",
        ),
        (
            lambda: _native.controllability(np.eye(2), [[1], [2**60 + 1]]),
            ValueError,
            r"B element 1 = 1152921504606846977",
        ),
        (lambda: _native.controllability(np.eye(2), [[1], [np.inf]]), ValueError, "B"),
    ],
)
def test_lossy_or_unclear_input_is_refused_naming_the_argument(call, error, match):
    with pytest.raises(error, match=match):
        call()


@pytest.mark.parametrize(
    "call, error, match",
    [
        (lambda t: t.update([1.5], [1.0]), TypeError, r"indices must be integers.*got list.*float64"),
        (lambda t: t.update([0, 1], np.array([True, False])), TypeError, r"priorities must be real numbers.*bool"),
        (lambda t: t.update([0], [float("nan")]), ValueError, "finite|NaN"),
        (lambda t: t.update([0], [[1.0]]), ValueError, r"priorities must have shape \(1,\)"),
        (lambda t: t.get([0.5]), TypeError, r"indices must be integers.*float64"),
        (lambda t: t.get(np.array([True])), TypeError, r"indices must be integers.*bool"),
        (lambda t: t.find(["0.5"]), TypeError, r"prefix_sums must be real numbers.*<U3"),
        (lambda t: t.find(np.array([2**60 + 1])), ValueError, r"prefix_sums element 0 = 1152921504606846977"),
    ],
)
def test_sumtree_refuses_lossy_input_and_stays_unchanged(call, error, match):
    tree = filled_tree()
    before = tree.leaves()
    with pytest.raises(error, match=match):
        call(tree)
    assert_same(tree.leaves(), before)


@pytest.mark.parametrize(
    "call, error, match",
    [
        (lambda b: b.update_priorities([1.5], [1.0]), TypeError, r"ids must be integers.*got list.*float64"),
        (
            lambda b: b.update_priorities(np.array([2**63], np.uint64), [1.0]),
            ValueError,
            r"ids element 0 = 9223372036854775808",
        ),
        (lambda b: b.update_priorities([0], [None]), TypeError, r"losses must be real numbers.*object"),
        (lambda b: b.update_priorities([0], [float("inf")]), ValueError, "losses"),
        (lambda b: b.update_priorities([0, 1], [1.0]), ValueError, r"losses must have shape \(2,\)"),
    ],
)
def test_update_priorities_refuses_lossy_input_and_stays_unchanged(call, error, match):
    buf = replay_with_windows()
    before = buf.state_dict()["priorities"]
    with pytest.raises(error, match=match):
        call(buf)
    assert_same(buf.state_dict()["priorities"], before)


def test_empty_lists_are_empty_inputs():
    """numpy reads [] as float64; as in numpy's indexing, it is no indices."""
    tree = filled_tree()
    before = tree.leaves()
    tree.update([], [])
    tree.update((), np.zeros(0))
    assert_same(tree.leaves(), before)
    assert_same(tree.get([]), np.zeros(0))
    assert replay_with_windows().update_priorities([], []) == 0
    with pytest.raises(TypeError, match="indices must be integers.*float64"):
        tree.get(np.zeros(0))  # an empty float array is still a float array


@pytest.mark.skipif(np.finfo(np.longdouble).eps >= np.finfo(np.float64).eps, reason="longdouble is float64 here")
def test_long_double_is_taken_only_when_float64_holds_it_exactly():
    exact = np.array([[0.5, 1.0], [2.0, 0.25]], np.longdouble)
    assert_same_rep(Representation(exact), Representation(exact.astype(np.float64)))
    finer = exact + np.finfo(np.longdouble).eps
    with pytest.raises(ValueError, match="matrix.*exactly.*float64"):
        Representation(finer)
    with pytest.raises(ValueError, match="A.*exactly.*float64"):
        _native.eigvals(np.array([["1e4000"]], np.longdouble))  # beyond float64: not silently inf


S, ACT, E = np.zeros((4, 3), np.float32), np.zeros((4, 2), np.float32), np.zeros(4, bool)
REP = Representation.signed_perm(QUAD_PERM, QUAD_SIGNS)
X32 = np.zeros((3, 12), np.float32)


@pytest.mark.parametrize(
    "call, match",
    [
        (
            lambda b: b.add(S.tolist(), ACT, E),
            r"^states must be a numpy array of dtype float32 \(np\.asarray\(states, np\.float32\)\), got list$",
        ),
        (
            lambda b: b.add(S.astype(np.float64), ACT, E),
            r"^states must be .*\(np\.asarray\(states, np\.float32\)\), got dtype float64$",
        ),
        (
            lambda b: b.add(S, nested_tuple(ACT.tolist()), E),
            r"^actions must be a numpy array of dtype float32 \(np\.asarray\(actions, np\.float32\)\), got tuple$",
        ),
        (
            lambda b: b.add(S, ACT, E.tolist()),
            r"^episode_starts must be a numpy array of dtype bool "
            r"\(np\.asarray\(episode_starts, np\.bool_\)\), got list$",
        ),
        (lambda b: b.add(S, ACT, E.astype(np.uint8)), r"^episode_starts must be .*np\.bool_\)\), got dtype uint8$"),
        (
            lambda b: REP.apply(X32.tolist()),
            r"^x must be a numpy array of dtype float32 or float64 \(np\.asarray\(x, np\.float32\)\), got list$",
        ),
        (
            lambda b: REP.apply(X32.astype(np.int64)),
            r"^x must be a numpy array of dtype float32 or float64 .*got dtype int64$",
        ),
        (
            lambda b: REP.apply_into(X32.tolist(), np.empty_like(X32)),
            r"^x must be a numpy array of dtype float32 or float64 .*got list$",
        ),
        (
            lambda b: REP.apply_into(X32, np.empty_like(X32).tolist()),
            r"^out must be a numpy array of dtype float32 like x \(np\.empty_like\(x\)\), got list$",
        ),
        (
            lambda b: REP.apply_into(X32, np.empty((3, 12))),
            r"^out must be a numpy array of dtype float32 like x .*got dtype float64$",
        ),
    ],
)
def test_large_arrays_stay_zero_copy_and_say_what_to_pass(call, match):
    buf = SequenceReplay(capacity=40, num_envs=4, state_dim=3, action_dim=2, horizon=2)
    with pytest.raises(TypeError, match=match):
        call(buf)
    assert len(buf) == 0 and buf.steps_added == 0


# Scalars follow the arrays' rule: integers for counts and seeds, numbers for
# rates and tolerances, never a bool; an out-of-range value names its argument.
SCALAR_REFUSALS = {
    "bool capacity": (lambda: SumTree(True), TypeError, r"^capacity must be an integer, got a bool$"),
    "float capacity": (lambda: SumTree(4.0), TypeError, r"^capacity must be an integer, got float$"),
    "huge capacity": (lambda: SumTree(2**70), ValueError, r"^capacity = 1180591620717411303424 is too large$"),
    "int beyond 128 bits": (lambda: SumTree(10**40), ValueError, r"^capacity = 1(0){40} is out of range$"),
    "bool batch_size": (lambda: SumTree(4).sample(True, 0), TypeError, r"^batch_size must be an integer, got a bool$"),
    "negative seed": (lambda: SumTree(4).sample(1, -1), ValueError, r"^seed must be in \[0, 2\*\*64\), got -1$"),
    "seed 2**64": (
        lambda: SumTree(4).sample(1, 2**64),
        ValueError,
        r"^seed must be in \[0, 2\*\*64\), got 18446744073709551616$",
    ),
    "bool num_envs": (
        lambda: SequenceReplay(40, True, 3, 2, 2),
        TypeError,
        r"^num_envs must be an integer, got a bool$",
    ),
    "bool alpha": (
        lambda: SequenceReplay(40, 2, 3, 2, 2, alpha=True),
        TypeError,
        r"^alpha must be a number, got a bool$",
    ),
    "text eps": (lambda: SequenceReplay(40, 2, 3, 2, 2, eps="1e-6"), TypeError, r"^eps must be a number, got str$"),
    "huge beta": (
        lambda: SequenceReplay(40, 2, 3, 2, 2).sample(1, 10**400, 0),
        ValueError,
        r"^beta = 1000.* is too large for a float64$",
    ),
    "bool atol": (
        lambda: Representation(np.eye(2)).is_orthogonal(True),
        TypeError,
        r"^atol must be a number, got a bool$",
    ),
    "bool rtol": (
        lambda: _native.controllability(np.eye(2), np.ones((2, 1)), rtol=False),
        TypeError,
        r"^rtol must be a number, got a bool$",
    ),
    "negative state capacity": (
        lambda: SequenceReplay.from_state_dict({**SequenceReplay(40, 2, 3, 2, 2).state_dict(), "capacity": -1}),
        ValueError,
        r"^replay state 'capacity' must be at least 0, got -1$",
    ),
}


@pytest.mark.parametrize("call, error, match", SCALAR_REFUSALS.values(), ids=SCALAR_REFUSALS.keys())
def test_scalars_are_integers_or_numbers_never_bools(call, error, match):
    with pytest.raises(error, match=match):
        call()


def test_integer_scalars_take_numpy_integers_and_any_64_bit_seed():
    tree = SumTree(np.int32(4))
    tree.update([0], [1.0])
    for seed in (0, 2**63, 2**64 - 1, np.uint64(2**64 - 1)):
        ids, _ = tree.sample(np.int64(3), seed)
        assert ids.tolist() == [0, 0, 0]
    buf = SequenceReplay(np.int64(40), 2, 3, 2, 2, alpha=np.float32(0.5), eps=1)
    assert (buf.alpha, buf.eps) == (0.5, 1.0)
    assert Representation(np.eye(2)).is_orthogonal(0)
