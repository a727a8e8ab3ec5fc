"""Benchmark of skoop._native against numpy baselines measured in the same run.

Each case times the native path and its baseline on the same data, reports the
median over repeats, and states the goal from the project's issue next to the
measured ratio. Run with ``skoop bench native`` (``--quick`` for small sizes).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from skoop import _native
from skoop.bench.common import Result, median_time, stand_dance_reps


@dataclass(frozen=True)
class Sizes:
    """Problem sizes; the defaults are the paper's scale (8192 envs x 24 steps)."""

    tree_capacity: int = 1_000_000
    minibatch: int = 256
    num_envs: int = 8192
    steps_per_iteration: int = 24
    state_dim: int = 47
    action_dim: int = 12
    replay_capacity: int = 1_000_000
    horizon: int = 5
    mirror_frames: int = 3  # 3 x 47 = 141, the stand-dance actor input
    latent_dim: int = 141
    repeats: int = 7

    @classmethod
    def quick(cls) -> Sizes:
        return cls(
            tree_capacity=100_000,
            num_envs=512,
            replay_capacity=100_000,
            latent_dim=48,
            repeats=3,
        )


def bench_sumtree(s: Sizes, rng: np.random.Generator) -> Result:
    """Sample a minibatch and write new priorities for it."""
    k = s.minibatch
    tree = _native.SumTree(s.tree_capacity)
    prios = rng.random(s.tree_capacity) + 1e-3
    tree.update(np.arange(s.tree_capacity, dtype=np.int64), prios)
    new = rng.random(k) + 1e-3
    rounds = 200
    seeds = iter(range(10**9))

    def native() -> None:
        for _ in range(rounds):
            idx, _ = tree.sample(k, next(seeds))
            tree.update(idx, new)

    flat = prios.copy()

    def numpy_prefix_sum() -> None:
        # the vectorised way to do it without a tree: a prefix sum per draw
        for _ in range(rounds):
            c = np.cumsum(flat)
            u = (np.arange(k) + rng.random(k)) * (c[-1] / k)
            idx = np.minimum(np.searchsorted(c, u, side="right"), s.tree_capacity - 1)
            flat[idx] = new

    t_nat = median_time(native, s.repeats) / (rounds * k)
    t_np = median_time(numpy_prefix_sum, max(1, s.repeats // 2)) / (rounds * k)
    ratio = t_np / t_nat
    return Result(
        case=f"sum-tree sample+update, batch {k}, capacity {s.tree_capacity:.0e} (per item)",
        time_s=t_nat,
        baselines_s={"numpy prefix-sum sampler": t_np},
        goal="<= 0.5 us per item and >= 10x numpy",
        metrics={"speedup_vs_numpy": ratio, "us_per_item": t_nat * 1e6},
        met=t_nat <= 0.5e-6 and ratio >= 10,
    )


def bench_replay_insert(s: Sizes, rng: np.random.Generator) -> Result:
    """Insert one PPO iteration (num_envs x steps) of transitions."""
    n, d, m, steps = s.num_envs, s.state_dim, s.action_dim, s.steps_per_iteration
    states = rng.standard_normal((steps, n, d), dtype=np.float32)
    actions = rng.standard_normal((steps, n, m), dtype=np.float32)
    starts = rng.random((steps, n)) < 1e-3
    buf = _native.SequenceReplay(s.replay_capacity, n, d, m, s.horizon)
    slots = buf.slots_per_env
    # Steady state, as in training after the first few iterations: the ring
    # is full (every page touched) and each add evicts the oldest step.
    for t in range(slots):
        buf.add(states[t % steps], actions[t % steps], starts[t % steps])

    def native() -> None:
        for t in range(steps):
            buf.add(states[t], actions[t], starts[t])

    ring_s = np.ones((slots, n, d), np.float32)
    ring_a = np.ones((slots, n, m), np.float32)
    head = [0]

    def numpy_ring_copy() -> None:
        # the floor: the memory copies alone, no priorities or episode logic
        for t in range(steps):
            ring_s[head[0] % slots] = states[t]
            ring_a[head[0] % slots] = actions[t]
            head[0] += 1

    # The reference inserted each transition from a Python loop into a
    # sum-tree buffer; mimic that with numpy rows and one tree update each
    # (with our native tree, so this baseline is faster than the reference's).
    flat_s = np.ones((s.replay_capacity, d), np.float32)
    flat_a = np.ones((s.replay_capacity, m), np.float32)
    tree = _native.SumTree(s.replay_capacity)
    one = np.ones(1)

    def python_loop() -> None:
        pos = 0
        for t in range(steps):
            for e in range(n):
                flat_s[pos] = states[t, e]
                flat_a[pos] = actions[t, e]
                tree.update(np.array([pos]), one)
                pos = (pos + 1) % s.replay_capacity

    t_nat = median_time(native, s.repeats)
    t_copy = median_time(numpy_ring_copy, s.repeats)
    t_loop = median_time(python_loop, 1)
    return Result(
        case=f"SequenceReplay insert of {n} envs x {steps} steps, d={d}, m={m}, capacity {s.replay_capacity:.0e}",
        time_s=t_nat,
        baselines_s={"numpy ring copy (floor)": t_copy, "per-transition Python loop (reference style)": t_loop},
        goal="<= 50 ms per iteration",
        metrics={"ms": t_nat * 1e3, "speedup_vs_python_loop": t_loop / t_nat, "overhead_vs_copy": t_nat / t_copy},
        met=t_nat <= 0.050,
    )


def bench_mirror(s: Sizes, rng: np.random.Generator) -> Result:
    rows = s.num_envs * s.steps_per_iteration
    rep = stand_dance_reps(s.mirror_frames)[0].native(1)
    perm, sign = rep.perm, rep.signs
    if perm is None or sign is None:
        raise ValueError("the mirror benchmark needs a signed-permutation representation")
    dim = len(perm)
    x = rng.standard_normal((rows, dim), dtype=np.float32)
    out = np.empty_like(x)
    sign32 = sign.astype(np.float32)

    t_into = median_time(lambda: rep.apply_into(x, out), s.repeats)
    t_new = median_time(lambda: rep.apply(x), s.repeats)
    t_fancy = median_time(lambda: np.multiply(x[:, perm], sign32, out=out), s.repeats)
    t_copy = median_time(lambda: np.copyto(out, x), s.repeats)
    t_copy_new = median_time(lambda: x.copy(), s.repeats)
    gbps = lambda t: x.nbytes / t / 1e9  # noqa: E731 - bytes of x mirrored per second
    return Result(
        case=f"mirror ({rows}, {dim}) float32 by a signed permutation (stand-dance observations)",
        time_s=t_into,
        baselines_s={
            "numpy x[:, perm] * signs": t_fancy,
            "numpy copy into out": t_copy,
            "native apply (allocates out)": t_new,
            "numpy x.copy() (allocates)": t_copy_new,
        },
        goal=">= 0.5 x copy bandwidth",
        metrics={
            "GB_per_s": gbps(t_into),
            "copy_GB_per_s": gbps(t_copy),
            "fraction_of_copy_bandwidth": t_copy / t_into,
            "allocating_fraction_of_copy": t_copy_new / t_new,
            "speedup_vs_numpy_fancy": t_fancy / t_into,
        },
        met=t_copy / t_into >= 0.5,
    )


def numpy_controllability(a: np.ndarray, b: np.ndarray) -> tuple[int, float]:
    blocks = [b]
    for _ in range(a.shape[0] - 1):
        blocks.append(a @ blocks[-1])
    sv = np.linalg.svd(np.hstack(blocks), compute_uv=False)
    return int(np.sum(sv > sv[0] * max(a.shape[0], a.shape[0] * b.shape[1]) * np.finfo(float).eps)), sv[0] / sv[-1]


def random_koopman(n: int, m: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """A well-scaled A (spectral radius about 1, like a trained model) and B."""
    q, _ = np.linalg.qr(rng.standard_normal((n, n)))
    a = q * rng.uniform(0.5, 1.0, n)
    return a, rng.standard_normal((n, m)) / np.sqrt(n)


def bench_analysis(s: Sizes, rng: np.random.Generator) -> list[Result]:
    n, m = s.latent_dim, s.action_dim
    a, b = random_koopman(n, m, rng)
    reps = max(3, s.repeats // 2)
    cases = [
        (f"eigvals, n={n}", lambda: _native.eigvals(a), "numpy.linalg.eigvals", lambda: np.linalg.eigvals(a)),
        (
            f"controllability (C, SVD, rank, cond), n={n}, m={m}",
            lambda: _native.controllability(a, b),
            "numpy blocks + svd",
            lambda: numpy_controllability(a, b),
        ),
    ]
    results = []
    for case, native_fn, baseline_name, baseline_fn in cases:
        t_nat, t_np = median_time(native_fn, reps), median_time(baseline_fn, reps)
        results.append(
            Result(
                case=case,
                time_s=t_nat,
                baselines_s={baseline_name: t_np},
                goal="report (no target)",
                metrics={"speedup_vs_numpy": t_np / t_nat},
            )
        )
    return results


def run(sizes: Sizes, seed: int = 0, threads: int = 0, progress: Callable[[str], None] = print) -> list[Result]:
    """Every case; `threads` is applied by the CLI (RAYON_NUM_THREADS) before the pool starts."""
    rng = np.random.default_rng(seed)
    results: list[Result] = []
    cases: list[tuple[str, Callable[[Sizes, np.random.Generator], Result | list[Result]]]] = [
        ("sum tree", bench_sumtree),
        ("replay insert", bench_replay_insert),
        ("mirroring", bench_mirror),
        ("analysis", bench_analysis),
    ]
    for name, fn in cases:
        progress(f"[bench native] {name} ...")
        r = fn(sizes, rng)
        results.extend(r if isinstance(r, list) else [r])
    return results
