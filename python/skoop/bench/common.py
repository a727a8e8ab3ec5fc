"""What every benchmark shares: timing, results, and their report."""

from __future__ import annotations

import json
import statistics
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from typing import Any

from skoop.symmetry import C2, Field, Joints, Named, ObservationLayout, Polar, Rep, VelocityCommand


@dataclass
class Result:
    """One case: the time of what is measured (`subject`) and of its baselines."""

    case: str
    time_s: float
    baselines_s: dict[str, float]
    goal: str
    metrics: dict[str, float] = field(default_factory=dict)
    met: bool | None = None
    subject: str = "native"


def median_time(fn: Callable[[], object], repeats: int) -> float:
    fn()  # warm-up: first-touch page faults, lazy thread pools
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def stand_dance_reps(frames: int) -> tuple[Rep, Rep]:
    """The stand-dance observation history's and the actions' representations
    (the frame of TASKS.md), as realistic data for the benchmarks."""
    from skoop.robots import CYBERDOG2

    j = Joints(CYBERDOG2.symmetry)
    frame = ObservationLayout(
        (
            Field("projected_gravity", Polar()),
            Field("projected_forward", Polar()),
            Field("commands", VelocityCommand()),
            Field("joint_pos", j),
            Field("joint_vel", j),
            Field("last_action", j),
            Field("rear_clock", Named(("RL", "RR"))),
        )
    )
    return frame.history(frames).rep(C2), CYBERDOG2.symmetry.rep(C2)


def paired_median_times(a: Callable[[], object], b: Callable[[], object], repeats: int) -> tuple[float, float]:
    """Median times of a and b, measured alternately so that load on a shared
    machine hits both alike."""
    a(), b()
    ta: list[float] = []
    tb: list[float] = []
    for _ in range(repeats):
        for fn, times in ((a, ta), (b, tb)):
            t0 = time.perf_counter()
            fn()
            times.append(time.perf_counter() - t0)
    return statistics.median(ta), statistics.median(tb)


def format_table(results: list[Result]) -> str:
    def fmt(t: float) -> str:
        return f"{t * 1e6:.3f} us" if t < 1e-3 else f"{t * 1e3:.2f} ms" if t < 1 else f"{t:.2f} s"

    lines = []
    for r in results:
        status = "" if r.met is None else ("  [goal met]" if r.met else "  [goal MISSED]")
        lines.append(f"{r.case}\n  {r.subject}: {fmt(r.time_s)}   goal: {r.goal}{status}")
        for name, t in r.baselines_s.items():
            lines.append(f"  {name}: {fmt(t)}")
        lines.append("  " + ", ".join(f"{k} = {v:.3g}" for k, v in r.metrics.items()))
    return "\n".join(lines)


def to_json(results: list[Result], sizes: Any) -> str:
    return json.dumps({"sizes": asdict(sizes), "results": [asdict(r) for r in results]}, indent=2)
