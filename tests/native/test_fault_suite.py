"""Every public entry point of ``skoop._native`` against hostile input, each
call in a child process (tests/native/sandbox.py), so an abort or a hang fails
one test instead of ending the session.

The rule under test (README "Bad input"): a call either does what it says,
checked here against numpy or the object's own invariants, or raises an
ordinary Python exception of a kind that names a misuse, with a message. A
panic crossing the FFI boundary, a dead process, a hang, a NaN where a number
was promised, or an object left in a state it cannot restore itself from, fails.

The cases are generated: each argument of each entry point, in turn, receives
each value of a catalogue of hostile values while the others stay valid.
"""

from __future__ import annotations

import itertools

import pytest

from tests.native.sandbox import Sandbox

#: exception types that name a misuse; anything else (pyo3's PanicException,
#: SystemError, a bare RuntimeError, ...) is a defect
ALLOWED = {
    "builtins.TypeError",
    "builtins.ValueError",
    "builtins.OverflowError",
    "builtins.MemoryError",
    "builtins.IndexError",
    "builtins.KeyError",
    "skoop._native.NumericalError",
    "builtins.NumericalError",
}

#: values for an array argument; the case id is the expression itself
HOSTILE_ARRAYS = [
    "None",
    "'abc'",
    "b'ab'",
    "3.5",
    "[]",
    "[[1, 2], [3]]",
    "[[]]",
    "[None]",
    "np.array([np.nan])",
    "np.array([np.inf])",
    "np.array([-np.inf])",
    "np.array([-1.0])",
    "np.array([1e308, 1e308])",
    "np.array([5e-324])",
    "np.array([2**63 - 1])",
    "np.array([-2**63])",
    "np.array([2**64 - 1], dtype=np.uint64)",
    "np.array([1.5])",
    "np.array([True, False])",
    "np.array([1 + 2j])",
    "np.array([object()])",
    "np.array(['1'])",
    "np.float64(1.0)",
    "np.zeros((2, 2, 2))",
    "np.zeros((1, 1, 1, 1, 1))",
    "np.arange(8.0)[::2]",
    "np.arange(8.0)[::-1]",
    "np.zeros(0)",
    "np.zeros((0, 0))",
    "np.zeros((0, 3))",
    "np.zeros(3, dtype='>f8')",
    "np.zeros(3, dtype=np.float16)",
    "np.zeros(3, dtype=np.float32)",
    "np.zeros(3, dtype=np.int8)",
    "np.zeros(3, dtype=[('a', 'f8')])",
    "np.ma.masked_array([1.0, 2.0], mask=[True, False])",
    "np.broadcast_to(np.int64(0), (2**40,))",
    "np.broadcast_to(np.float64(1.0), (2**40,))",
    "np.broadcast_to(np.float32(1.0), (2**20, 2**20))",
    "np.broadcast_to(np.bool_(True), (2**40,))",
    "np.broadcast_to(np.float64(np.nan), (2**40,))",
]

#: values for a scalar argument
HOSTILE_SCALARS = [
    "None",
    "'x'",
    "-1",
    "0",
    "1",
    "2**31",
    "2**63",
    "2**64",
    "10**30",
    "-2**63 - 1",
    "float('nan')",
    "float('inf')",
    "-float('inf')",
    "1.5",
    "1e-320",
    "True",
    "np.int64(-1)",
    "np.float32(2.0)",
    "[1]",
]

# --- the invariants each object must keep after any call that returned

SUMTREE_OK = """
leaves = t.leaves()
assert leaves.shape == (t.capacity,), leaves.shape
assert np.all(np.isfinite(leaves)) and np.all(leaves >= 0), leaves
assert np.isclose(t.total(), leaves.sum(), rtol=1e-9, atol=0), (t.total(), leaves.sum())
assert t.max() == (leaves.max() if len(leaves) else 0.0), (t.max(), leaves.max())
"""

REPLAY_OK = """
assert 0 <= len(b) <= b.capacity
assert np.isfinite(b.total_priority) and b.total_priority >= 0
assert np.isfinite(b.new_window_priority) and b.new_window_priority > 0
r = SequenceReplay.from_state_dict(b.state_dict())
assert len(r) == len(b) and r.steps_added == b.steps_added
if len(b):
    batch = b.sample(8, 1.0, 0)
    assert (
        np.all(np.isfinite(batch['weights'])) and np.all(batch['weights'] >= 0) and batch['weights'].max() == 1
    ), batch['weights']
    assert batch['states'].shape == (8, b.horizon + 1, b.state_dim)
"""

REP_OK = """
m = rep.matrix()
assert m.shape == (rep.dim, rep.dim) and np.all(np.isfinite(m)), m
"""

# setup, call (with the placeholders of its arguments), valid values, check after
Entry = tuple[str, str, dict[str, str], str]

ENTRIES: dict[str, Entry] = {
    "SumTree()": ("", "t = SumTree({capacity})", {"capacity": "4"}, SUMTREE_OK),
    "SumTree.update": (
        "t = SumTree(4)",
        "t.update({indices}, {priorities})",
        {"indices": "[0, 3]", "priorities": "[1.0, 2.0]"},
        SUMTREE_OK,
    ),
    "SumTree.get": (
        "t = SumTree(4); t.update([1], [2.0])",
        "result = t.get({indices})",
        {"indices": "[1, 2]"},
        SUMTREE_OK + "assert np.all(np.isfinite(result))",
    ),
    "SumTree.find": (
        "t = SumTree(4); t.update([0, 1], [1.0, 2.0])",
        "result = t.find({prefix_sums})",
        {"prefix_sums": "[0.5, 2.5]"},
        SUMTREE_OK + "assert np.all((result >= 0) & (result < 4)) and np.all(t.get(result) > 0), result",
    ),
    "SumTree.sample": (
        "t = SumTree(4); t.update([0, 1], [1.0, 2.0])",
        "i, p = t.sample({batch_size}, {seed})",
        {"batch_size": "3", "seed": "0"},
        SUMTREE_OK + "assert np.all(p > 0) and np.all(np.isfinite(p)) and np.all(t.get(i) > 0)",
    ),
    "SequenceReplay()": (
        "",
        "b = SequenceReplay({capacity}, {num_envs}, {state_dim}, {action_dim}, {horizon}, alpha={alpha}, eps={eps}); "
        "b.add(np.zeros((b.num_envs, b.state_dim), np.float32), np.zeros((b.num_envs, b.action_dim), np.float32), "
        "np.ones(b.num_envs, bool)) if b.num_envs * (b.state_dim + b.action_dim) < 10**6 else None",
        {
            "capacity": "40",
            "num_envs": "2",
            "state_dim": "3",
            "action_dim": "2",
            "horizon": "2",
            "alpha": "0.6",
            "eps": "1e-6",
        },
        REPLAY_OK,
    ),
    "SequenceReplay.add": (
        "b = SequenceReplay(40, 2, 3, 2, 2)",
        "b.add({states}, {actions}, {episode_starts})",
        {
            "states": "np.ones((2, 3), np.float32)",
            "actions": "np.ones((2, 2), np.float32)",
            "episode_starts": "np.ones(2, bool)",
        },
        REPLAY_OK,
    ),
    "SequenceReplay.sample": (
        "b = SequenceReplay(40, 2, 3, 2, 2)\n"
        "for k in range(5): b.add(np.full((2, 3), k, np.float32), np.ones((2, 2), np.float32), np.array([k == 0] * 2))",
        "batch = b.sample({batch_size}, {beta}, {seed})",
        {"batch_size": "4", "beta": "0.4", "seed": "1"},
        REPLAY_OK + "assert np.all(np.isfinite(batch['weights'])) and batch['weights'].max() == 1, batch['weights']",
    ),
    "SequenceReplay.update_priorities": (
        "b = SequenceReplay(40, 2, 3, 2, 2)\n"
        "for k in range(5): b.add(np.full((2, 3), k, np.float32), np.ones((2, 2), np.float32), np.array([k == 0] * 2))"
        "\nids = b.sample(4, 0.4, 0)['ids']",
        "result = b.update_priorities({ids}, {losses})",
        {"ids": "ids", "losses": "np.ones(4)"},
        REPLAY_OK,
    ),
    "SequenceReplay.from_state_dict": (
        "b0 = SequenceReplay(40, 2, 3, 2, 2)\n"
        "for k in range(5): b0.add(np.full((2, 3), k, np.float32), np.ones((2, 2), np.float32), np.array([k == 0] * 2))"
        "\nd = b0.state_dict()",
        "d[{key}] = {value}; b = SequenceReplay.from_state_dict(d)",
        {"key": "'steps_added'", "value": "d['steps_added']"},
        REPLAY_OK,
    ),
    "Representation()": ("", "rep = Representation({matrix})", {"matrix": "np.eye(3)"}, REP_OK),
    "Representation.signed_perm": (
        "",
        "rep = Representation.signed_perm({perm}, {signs})",
        {"perm": "[1, 0, 2]", "signs": "[1.0, 1.0, -1.0]"},
        REP_OK,
    ),
    "Representation.apply": (
        "rep = Representation.signed_perm([1, 0, 2], [1.0, 1.0, -1.0])",
        "x = {x}; result = rep.apply(x)",
        {"x": "np.ones((4, 3))"},
        REP_OK + "assert np.array_equal(result, np.asarray(x) @ rep.matrix().T.astype(np.asarray(x).dtype))",
    ),
    "Representation.apply(dense)": (
        "rep = Representation(np.array([[0.6, -0.8, 0], [0.8, 0.6, 0], [0, 0, 1.0]]))",
        "x = {x}; result = rep.apply(x)",
        {"x": "np.ones((4, 3))"},
        REP_OK + "assert np.allclose(result, np.asarray(x) @ rep.matrix().T, equal_nan=True)",
    ),
    "Representation.apply_into": (
        "rep = Representation.signed_perm([1, 0, 2], [1.0, 1.0, -1.0])",
        "x = {x}; out = {out}; rep.apply_into(x, out)",
        {"x": "np.ones((4, 3))", "out": "np.empty((4, 3))"},
        REP_OK + "assert np.array_equal(out, np.asarray(x) @ rep.matrix().T)",
    ),
    "Representation.is_orthogonal": (
        "rep = Representation(np.eye(3))",
        "result = rep.is_orthogonal({atol})",
        {"atol": "1e-10"},
        REP_OK + "assert result is True",
    ),
    "Representation.compose": (
        "rep0 = Representation(np.eye(3))",
        "rep = rep0.compose({other})",
        {"other": "Representation.signed_perm([1, 0, 2], [1.0, 1.0, 1.0])"},
        REP_OK,
    ),
    "Representation.direct_sum": (
        "rep0 = Representation(np.eye(3))",
        "rep = rep0.direct_sum({other})",
        {"other": "Representation(np.eye(2))"},
        REP_OK,
    ),
    "eigvals": (
        "",
        "a = {a}; result = eigvals(a)",
        {"a": "np.diag([1.0, -2.0])"},
        "assert np.all(np.isfinite(result))\n"
        "assert np.allclose(np.sort_complex(result), np.sort_complex(np.linalg.eigvals(np.asarray(a, float))))",
    ),
    "spectral_radius": (
        "",
        "a = {a}; result = spectral_radius(a)",
        {"a": "np.diag([1.0, -2.0])"},
        "assert np.isfinite(result) and result >= 0\n"
        "assert np.isclose(result, np.abs(np.linalg.eigvals(np.asarray(a, float))).max())",
    ),
    "controllability": (
        "",
        "a = {a}; b = {b}; result = controllability(a, b, rtol={rtol})",
        {"a": "np.diag([1.0, 0.5])", "b": "np.ones((2, 1))", "rtol": "None"},
        "assert 0 <= result['rank'] <= len(result['singular_values'])\n"
        "assert np.all(np.isfinite(result['singular_values'])) and np.isfinite(result['tol'])",
    ),
    "invariant_mode": (
        "",
        "a = {a}; result = invariant_mode(a)",
        {"a": "np.diag([1.0, 0.5])"},
        "assert np.isfinite(result['eigenvalue']) and np.all(np.isfinite(result['only'])) "
        "and np.all(np.isfinite(result['removed']))",
    ),
}

#: scalar parameters (the rest are arrays or objects)
SCALARS = {
    "capacity",
    "batch_size",
    "seed",
    "num_envs",
    "state_dim",
    "action_dim",
    "horizon",
    "alpha",
    "eps",
    "beta",
    "atol",
    "rtol",
}

#: values for the other kinds of argument
HOSTILE_OTHERS = {
    "other": [
        "None",
        "np.eye(3)",
        "Representation(np.eye(4))",
        "Representation(np.diag([1.0, 1.0, 2.0]))",
        "Representation.signed_perm([0], [1.0])",
    ],
    "key": [
        repr(k)
        for k in [
            "format",
            "capacity",
            "num_envs",
            "state_dim",
            "action_dim",
            "horizon",
            "alpha",
            "eps",
            "steps_added",
            "states",
            "actions",
            "episode_starts",
            "steps_in_episode",
            "priorities",
            "valid",
        ]
    ],
    "out": [
        "np.empty((4, 3), np.float32)",
        "np.empty((3, 4))",
        "np.empty((4, 3))[:, ::-1]",
        "np.empty((4, 3))[::2]",
        "x",
        "np.broadcast_to(np.empty(3), (4, 3))",
        "None",
    ],
}


def cases():
    for name, (_setup, _call, valid, _check) in ENTRIES.items():
        yield pytest.param(name, dict(valid), id=f"{name}-valid")
        for param in valid:
            if param == "key":
                continue  # swept together with `value` below
            if param == "value":
                for key, value in itertools.product(HOSTILE_OTHERS["key"], HOSTILE_ARRAYS + HOSTILE_SCALARS):
                    yield pytest.param(name, {"key": key, "value": value}, id=f"{name}-{key}={value}")
                continue
            values = HOSTILE_OTHERS.get(param) or (HOSTILE_SCALARS if param in SCALARS else HOSTILE_ARRAYS)
            for value in values:
                yield pytest.param(name, {**valid, param: value}, id=f"{name}-{param}={value}")


@pytest.fixture(scope="module")
def sandbox():
    box = Sandbox()
    yield box
    box.close()


def judge(outcome) -> None:
    assert outcome.died is None and not outcome.hung, outcome.describe()
    if outcome.error is not None:
        assert outcome.is_exception and outcome.error in ALLOWED, outcome.describe()
        assert outcome.message.strip(), f"an error without a message: {outcome.describe()}"


@pytest.mark.parametrize("entry, args", list(cases()))
def test_hostile_argument(sandbox, entry, args):
    setup, call, valid, check = ENTRIES[entry]
    code = f"{setup}\n{call.format(**args)}"
    outcome = sandbox.run(code)
    judge(outcome)
    if args == valid:
        # else every hostile case of the row would pass by raising for the setup's sake
        assert outcome.returned, f"the valid call of the row fails: {outcome.describe()}"
    if outcome.returned:
        # what it returned, or the state it left, must hold up
        after = sandbox.run(f"{code}\n{check}")
        assert after.returned, f"the call returned, but its result or the object's state is wrong: {after.describe()}"


def test_every_public_entry_point_is_covered(sandbox):
    """A new function or method of _native must get a row in ENTRIES. Methods
    without arguments are exercised by the invariant checks after each call."""
    without_arguments = {
        "SumTree": {"capacity", "total", "max", "leaves"},
        "SequenceReplay": {
            "capacity",
            "num_envs",
            "state_dim",
            "action_dim",
            "horizon",
            "alpha",
            "eps",
            "steps_added",
            "slots_per_env",
            "total_priority",
            "new_window_priority",
            "state_dict",
        },
        "Representation": {"dim", "is_signed_permutation", "perm", "signs", "matrix"},
    }
    public = sandbox.run(
        "import skoop._native as n, inspect\n"
        "result = {k: [m for m in dir(v) if not m.startswith('_')] if inspect.isclass(v) else None"
        " for k, v in vars(n).items() if callable(v) and not k.startswith('_') and k != 'NumericalError'}"
    ).result
    covered = {entry.split("(")[0] for entry in ENTRIES}  # "SumTree()" covers the constructor
    missing = [name for name in public if name not in covered]
    for name, members in public.items():
        missing += [
            f"{name}.{m}" for m in members or () if f"{name}.{m}" not in covered and m not in without_arguments[name]
        ]
    assert not missing, f"entry points without fault cases: {missing}"


def test_the_sandbox_reports_an_abort_as_a_death(sandbox):
    """The harness itself: an abort in the child is seen, and the next call works."""
    died = sandbox.run("import os; os.abort()")
    assert died.died is not None and died.died < 0, died.describe()
    assert sandbox.run("result = SumTree(2).capacity").result == 2
