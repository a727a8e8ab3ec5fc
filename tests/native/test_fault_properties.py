"""Generated sequences of calls into ``skoop._native``, run in a child process
(tests/native/sandbox.py) and checked against numpy and pure-Python models.

Where test_fault_suite.py varies one argument at a time, these let hypothesis
pick whole histories, floats from the full range (NaN, infinities, subnormals,
the largest finite values) included: each call must either do what the model
says or refuse with an ordinary error, and a refused call must leave the
object exactly as it was.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from tests.native.sandbox import Sandbox
from tests.native.test_fault_suite import ALLOWED

SETTINGS = settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])

any_float = st.floats(allow_nan=True, allow_infinity=True, width=64)
priority = st.one_of(st.floats(0.0, 1e6), any_float)


@pytest.fixture(scope="module")
def sandbox():
    box = Sandbox()
    yield box
    box.close()


def run(sandbox, code, **variables):
    outcome = sandbox.run(code, **variables)
    assert outcome.returned, outcome.describe()
    return outcome.result


# --- SumTree: a list of priorities is the model

SUMTREE_HISTORY = """
t = SumTree(capacity)
result = []
for indices, priorities in ops:
    try:
        t.update(indices, priorities)
        error = None
    except BaseException as e:
        error = f"{type(e).__module__}.{type(e).__qualname__}"
    result.append((error, t.leaves(), t.total(), t.max()))
"""


@SETTINGS
@given(
    capacity=st.integers(1, 40),
    ops=st.lists(st.lists(st.tuples(st.integers(-3, 45), priority), max_size=6), min_size=1, max_size=8),
)
def test_sumtree_follows_a_list_of_priorities(sandbox, capacity, ops):
    calls = [(np.array([i for i, _ in op], np.int64), np.array([p for _, p in op])) for op in ops]
    steps = run(sandbox, SUMTREE_HISTORY, capacity=capacity, ops=calls)
    model = np.zeros(capacity)
    for (indices, priorities), (error, leaves, total, top) in zip(calls, steps, strict=True):
        valid = np.all((indices >= 0) & (indices < capacity)) and np.all(np.isfinite(priorities) & (priorities >= 0))
        if valid:
            after = model.copy()
            after[indices] = priorities  # a repeated index: the last value wins
            valid = np.isfinite(after.sum())
        assert (error is None) == bool(valid), f"update({indices}, {priorities}) on {model}: {error or 'accepted'}"
        if error is not None:
            assert error in ALLOWED, error
        else:
            model = after
        np.testing.assert_array_equal(leaves, model)  # a refused update changes nothing
        assert total == pytest.approx(model.sum(), rel=1e-12, abs=0)
        assert top == (model.max() if capacity else 0.0)


SUMTREE_FIND = """
t = SumTree(len(p))
t.update(np.arange(len(p)), p)
result = (t.find(queries), t.sample(64, seed))
"""


@SETTINGS
@given(
    p=st.lists(st.one_of(st.just(0.0), st.floats(1e-300, 1e300)), min_size=1, max_size=30).filter(
        lambda p: 0 < sum(p) < 1e300
    ),
    fractions=st.lists(st.floats(0.0, 1.0, exclude_max=True), min_size=1, max_size=10),
    seed=st.integers(0, 2**64 - 1),
)
def test_sumtree_find_and_sample_land_on_positive_leaves(sandbox, p, fractions, seed):
    p = np.array(p)
    queries = np.array(fractions) * p.sum()
    found, (ids, priorities) = run(sandbox, SUMTREE_FIND, p=p, queries=queries, seed=seed)
    cum = np.cumsum(p)
    for q, i in zip(queries, found, strict=True):
        assert p[i] > 0, f"find({q}) gave the empty leaf {i}"
        # the leaf whose interval holds q, up to the rounding of sums over a tree vs a prefix
        slack = 1e-12 * p.sum()
        assert cum[i] - p[i] - slack <= q <= cum[i] + slack, (q, i, cum)
    assert np.all(p[ids] > 0)
    np.testing.assert_array_equal(priorities, p[ids])  # the priorities of the drawn leaves


# --- SequenceReplay: a list of episode labels per env is the model of its windows

REPLAY_HISTORY = """
b = SequenceReplay(capacity, num_envs, state_dim, action_dim, horizon, alpha=alpha, eps=eps)
result = []
for kind, args in ops:
    try:
        if kind == "add":
            starts = args
            b.add(np.ones((num_envs, state_dim), np.float32), np.ones((num_envs, action_dim), np.float32), starts)
        elif kind == "update":
            losses = args  # for windows just sampled (none to update in an empty buffer)
            if len(b):
                b.update_priorities(b.sample(len(losses), 1.0, 0)["ids"], losses)
        elif kind == "sample":
            batch_size, beta, seed = args
            w = b.sample(batch_size, beta, seed)["weights"]
            # normalised by their maximum; a large beta may underflow float32 to 0, never to NaN
            assert np.all(np.isfinite(w)) and np.all(w >= 0) and w.max() == 1, w
        else:
            restored = SequenceReplay.from_state_dict(b.state_dict())
            assert len(restored) == len(b) and restored.total_priority == b.total_priority
            b = restored
        error = None
    except AssertionError:
        raise
    except BaseException as e:
        error = f"{type(e).__module__}.{type(e).__qualname__}"
    result.append((kind, error, len(b), b.total_priority, b.new_window_priority))
"""


def replay_ops(num_envs):
    add = st.tuples(
        st.just("add"), st.lists(st.booleans(), min_size=num_envs, max_size=num_envs).map(lambda s: np.array(s))
    )
    update = st.tuples(st.just("update"), st.lists(priority, min_size=1, max_size=5).map(np.array))
    sample = st.tuples(
        st.just("sample"),
        st.tuples(st.integers(1, 20), st.one_of(st.floats(0, 10), any_float), st.integers(0, 2**64 - 1)),
    )
    restore = st.tuples(st.just("restore"), st.none())
    return st.lists(st.one_of(add, add, update, sample, restore), min_size=1, max_size=25)


@st.composite
def replay_histories(draw):
    num_envs = draw(st.integers(1, 4))
    horizon = draw(st.integers(1, 4))
    slots = draw(st.integers(horizon + 1, 8))
    alpha = draw(st.one_of(st.floats(0.0, 3.0), st.floats(3.0, 200.0)))
    eps = draw(st.one_of(st.floats(1e-300, 1.0), st.just(1e-6)))
    return dict(
        capacity=num_envs * slots,
        num_envs=num_envs,
        state_dim=draw(st.integers(1, 3)),
        action_dim=draw(st.integers(1, 2)),
        horizon=horizon,
        alpha=alpha,
        eps=eps,
    ), draw(replay_ops(num_envs))


def model_len(labels: list[list[int]], slots: int, horizon: int) -> int:
    """Windows of horizon + 1 stored steps of one episode, over all envs."""
    count = 0
    for env in labels:
        stored = env[-slots:]
        count += sum(len(set(stored[k : k + horizon + 1])) == 1 for k in range(len(stored) - horizon))
    return count


@SETTINGS
@given(replay_histories())
def test_sequence_replay_keeps_its_windows_and_its_word(sandbox, history):
    kwargs, ops = history
    result = run(sandbox, REPLAY_HISTORY, ops=ops, **kwargs)
    slots = kwargs["capacity"] // kwargs["num_envs"]
    labels: list[list[int]] = [[] for _ in range(kwargs["num_envs"])]
    episode = [-1] * kwargs["num_envs"]
    windows_before, total_before = 0, 0.0
    for (kind, args), (_, error, length, total, newcomer) in zip(ops, result, strict=True):
        if error is not None:
            assert error in ALLOWED, f"{kind} raised {error}"
        if kind == "add":
            assert error is None, f"a valid add was refused: {error}"
            for e, start in enumerate(args):
                # an env's first step starts an episode whatever the flag says
                episode[e] += 1 if (start or not labels[e]) else 0
                labels[e].append(episode[e])
        elif kind == "update" and windows_before:
            valid = bool(np.all(np.isfinite(args) & (args >= 0)))
            with np.errstate(all="ignore"):
                # priorities (loss + eps)^alpha far from float64's limit, all of them together
                tame = (
                    valid
                    and np.all((args + kwargs["eps"]) ** kwargs["alpha"] * kwargs["capacity"] < 1e300)
                    and total_before < 1e300
                )
            assert error is None or not tame, f"losses {args} were refused: {error}"
            assert error is not None or valid, f"losses {args} were accepted"
        elif kind == "sample" and error is None:
            assert np.isfinite(args[1]) and args[1] >= 0, f"beta {args[1]} was accepted"
        assert kind != "restore" or error is None, f"the buffer could not restore itself: {error}"
        assert length == model_len(labels, slots, kwargs["horizon"])
        assert np.isfinite(total) and total >= 0 and (total > 0) == (length > 0)
        assert np.isfinite(newcomer) and newcomer > 0
        windows_before, total_before = length, total


# --- Representation against numpy


@SETTINGS
@given(
    d=st.integers(1, 6),
    data=st.data(),
    dtype=st.sampled_from([np.float32, np.float64]),
)
def test_representation_apply_matches_numpy_or_refuses(sandbox, d, data, dtype):
    matrix = np.array(
        data.draw(st.lists(st.one_of(st.floats(-2, 2), any_float), min_size=d * d, max_size=d * d))
    ).reshape(d, d)
    rows = data.draw(st.integers(0, 5))
    x = np.array(
        data.draw(
            st.lists(
                st.one_of(
                    st.floats(-1e3, 1e3, width=32),
                    any_float.map(lambda v: float(np.float32(v)) if np.isfinite(np.float32(v)) else v),
                ),
                min_size=rows * d,
                max_size=rows * d,
            )
        ),
        dtype,
    ).reshape(rows, d)
    outcome = sandbox.run("rep = Representation(matrix); result = (rep.matrix(), rep.apply(x))", matrix=matrix, x=x)
    if not np.all(np.isfinite(matrix)):
        assert outcome.error == "builtins.ValueError", outcome.describe()
        return
    if not np.all(np.isfinite(x)):
        assert outcome.error == "builtins.ValueError", outcome.describe()
        return
    with np.errstate(all="ignore"):
        expected = x @ matrix.T.astype(dtype)
    if not np.all(np.isfinite(expected)):
        # an overflow of the product: a refusal or infinities are both honest
        assert outcome.returned or outcome.error in ALLOWED, outcome.describe()
        return
    assert outcome.returned, outcome.describe()
    stored, out = outcome.result
    np.testing.assert_array_equal(stored, matrix)
    assert out.dtype == dtype
    np.testing.assert_allclose(
        out,
        expected,
        rtol=1e-5 if dtype == np.float32 else 1e-12,
        atol=1e-30 + 1e-6 * np.abs(x).max(initial=0) * np.abs(matrix).max(),
    )


# --- the analysis routines against numpy.linalg


@SETTINGS
@given(n=st.integers(1, 6), data=st.data())
def test_eigvals_and_spectral_radius_match_numpy_or_refuse(sandbox, n, data):
    entries = st.one_of(st.floats(-10, 10), st.floats(-1e150, 1e150), any_float)
    a = np.array(data.draw(st.lists(entries, min_size=n * n, max_size=n * n))).reshape(n, n)
    outcome = sandbox.run("result = (eigvals(a), spectral_radius(a))", a=a)
    if not np.all(np.isfinite(a)):
        assert outcome.error in ALLOWED, outcome.describe()
        return
    if outcome.error is not None:
        # only a numerical failure may refuse a finite matrix
        assert outcome.error.endswith("NumericalError"), outcome.describe()
        return
    assert outcome.returned, outcome.describe()
    lam, rho = outcome.result
    assert np.all(np.isfinite(lam)) and np.isfinite(rho)
    ref = np.linalg.eigvals(a)
    scale = max(np.abs(a).max(), 1e-300)
    assert rho == pytest.approx(np.abs(lam).max(), rel=1e-12)
    # eigenvalues are ill-conditioned in general: compare as a multiset, to a tolerance of the matrix's scale
    tol = 1e-6 * scale
    for v in ref:
        assert np.min(np.abs(lam - v)) <= tol + 1e-3 * np.abs(v) or n > 1 and _defective(a), (lam, ref)


def _defective(a) -> bool:
    """A nearly defective matrix: eigenvalues move by O(eps^(1/k)); no fixed tolerance applies."""
    w, v = np.linalg.eig(a)
    return np.linalg.cond(v) > 1e6


@SETTINGS
@given(n=st.integers(1, 5), m=st.integers(1, 3), data=st.data())
def test_controllability_rank_matches_numpy(sandbox, n, m, data):
    entries = st.one_of(st.integers(-3, 3).map(float), st.floats(-10, 10), any_float)
    a = np.array(data.draw(st.lists(entries, min_size=n * n, max_size=n * n))).reshape(n, n)
    b = np.array(data.draw(st.lists(entries, min_size=n * m, max_size=n * m))).reshape(n, m)
    outcome = sandbox.run("result = controllability(a, b)", a=a, b=b)
    if not (np.all(np.isfinite(a)) and np.all(np.isfinite(b))):
        assert outcome.error in ALLOWED, outcome.describe()
        return
    if outcome.error is not None:
        assert outcome.error.endswith(("NumericalError", "OverflowError")), outcome.describe()
        return
    c = outcome.result
    assert np.all(np.isfinite(c["singular_values"])) and np.isfinite(c["tol"])
    with np.errstate(all="ignore"):
        blocks = [b]
        for _ in range(n - 1):
            blocks.append(a @ blocks[-1])
        krylov = np.hstack(blocks)
    if not np.all(np.isfinite(krylov)):
        return
    s = np.linalg.svd(krylov, compute_uv=False)
    np.testing.assert_allclose(c["singular_values"], s, rtol=1e-8, atol=1e-10 * s.max(initial=0))
    # the rank where no singular value sits at the threshold
    if np.all(np.abs(s - c["tol"]) > 1e-6 * max(c["tol"], 1e-300)):
        assert c["rank"] == int(np.sum(s > c["tol"]))
