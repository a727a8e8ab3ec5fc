"""Check a task's declared symmetry against its real simulation.

Half of the envs are made the exact sagittal mirror of the other half
(parameters, state, action history, task state); both halves step with
mirrored actions; then the next states must be mirrors, every observation
group of a mirrored env must be the declared representation applied to the
original's, and every reward term must be equal. The report names the field
(or state component, or reward term) with the largest error, which is how a
wrong mirror map shows itself before a training run is wasted on it.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from skoop.envs import make_task, task_config
from skoop.envs.legged import LeggedTask
from skoop.envs.mirroring import mirror_env, mirrored_state
from skoop.symmetry import C2, ObservationLayout


@dataclass
class GroupError:
    group: str
    max_error: float
    worst: str  # the field (or state component) with the largest error

    def ok(self, tol: float) -> bool:
        return self.max_error <= tol


@dataclass
class SymmetryReport:
    task: str
    robot: str
    pairs: int
    steps: int
    errors: list[GroupError]
    compared: int  # pair-steps in which neither env reset, so states could be compared
    termination_mismatches: int  # pair-steps in which only one of the two envs terminated
    reward_terms: frozenset[str] = frozenset()  # the reward terms compared (each of the task's, normally)

    def worst(self) -> GroupError:
        return max(self.errors, key=lambda e: e.max_error)

    def ok(self, tol: float = 1e-5) -> bool:
        return self.compared > 0 and self.termination_mismatches == 0 and all(e.ok(tol) for e in self.errors)

    def table(self, tol: float = 1e-5) -> str:
        lines = [
            f"symmetry check of {self.task!r} on {self.robot!r}: {self.pairs} mirrored pairs x {self.steps} steps,"
            f" {self.compared} pair-steps compared (tolerance {tol:g})"
        ]
        for e in self.errors:
            lines.append(
                f"  {e.group:<12} max error {e.max_error:10.3e}   {'ok' if e.ok(tol) else 'WRONG'}   worst: {e.worst}"
            )
        lines.append(
            "  terminations "
            f"{'agree' if not self.termination_mismatches else f'DISAGREE in {self.termination_mismatches} pair-steps'}"
        )
        if self.compared == 0:
            lines.append("  NOTHING COMPARED: every pair reset during the check (try more pairs or steps)")
        return "\n".join(lines)


def _worst_field(layout: ObservationLayout, err: np.ndarray) -> tuple[float, str]:
    per_coord = err.max(axis=0)
    i = int(np.argmax(per_coord))
    return float(
        per_coord[i]
    ), f"{layout.field_at(i).name} (coordinate {i - layout.offsets[layout.fields.index(layout.field_at(i))]})"


def _state_errors(task: LeggedTask, src: np.ndarray, dst: np.ndarray) -> tuple[float, str]:
    q, v = task.sim.qpos, task.sim.qvel
    want_q, want_v = mirrored_state(task, q[src], v[src])
    nj = task.nj
    # q and -q are the same rotation
    quat_err = np.minimum(np.abs(want_q[:, 3:7] - q[dst, 3:7]), np.abs(want_q[:, 3:7] + q[dst, 3:7]))
    parts = {
        "base position": np.abs(want_q[:, :3] - q[dst, :3]),
        "base orientation": quat_err,
        "joint positions": np.abs(want_q[:, 7 : 7 + nj] - q[dst, 7 : 7 + nj]),
        "task objects (qpos)": np.abs(want_q[:, 7 + nj :] - q[dst, 7 + nj :]),
        "base linear velocity": np.abs(want_v[:, :3] - v[dst, :3]),
        "base angular velocity": np.abs(want_v[:, 3:6] - v[dst, 3:6]),
        "joint velocities": np.abs(want_v[:, 6 : 6 + nj] - v[dst, 6 : 6 + nj]),
        "task objects (qvel)": np.abs(want_v[:, 6 + nj :] - v[dst, 6 + nj :]),
    }
    name = max(parts, key=lambda k: parts[k].max(initial=0.0))
    return float(parts[name].max(initial=0.0)), name


def check_symmetry(
    task_name: str,
    robot: str = "cyberdog2",
    pairs: int = 8,
    steps: int = 5,
    seed: int = 0,
    task: LeggedTask | None = None,
) -> SymmetryReport:
    """Run the check; `task` may be given pre-built (its env count must be even)."""
    if task is None:
        cfg = task_config(task_name)
        cfg = dataclasses.replace(
            cfg,
            num_envs=2 * pairs,
            seed=seed,
            push_velocity=0.0,  # pushes are random: they would break the pairing
            randomization=dataclasses.replace(cfg.randomization, observation_noise=False),
        )
        task = make_task(task_name, cfg, robot)
    n = task.num_envs // 2
    src, dst = np.arange(n), np.arange(n, 2 * n)
    reps = task.representations(C2)
    layouts = {"policy": task.policy_layout, "privileged": task.privileged_layout, "koopman": task.frame_layout}
    rng = np.random.default_rng(seed)
    act = reps["actions"]
    # a few steps with moderate random actions for a non-trivial state
    for _ in range(3):
        task.step(rng.uniform(-0.5, 0.5, (task.num_envs, task.nj)))
    worst = {g: (0.0, "exact") for g in ("dynamics", "reward", *layouts)}
    compared = mismatches = 0
    terms_seen: set[str] = set()

    def keep(group: str, value: float, where: str) -> None:
        if value > worst[group][0]:
            worst[group] = (value, where)

    for _ in range(steps):
        mirror_env(task, src, dst)
        a = rng.uniform(-0.5, 0.5, (n, task.nj))
        obs, rew, done, _, _ = task.step(np.concatenate([a, act.act(1, a)]))
        mismatches += int(np.sum(done[src] != done[dst]))
        alive = np.flatnonzero(~(done[src] | done[dst]))  # a reset draws new random states
        compared += len(alive)
        if len(alive) == 0:
            continue
        s, d = src[alive], dst[alive]
        keep("dynamics", *_state_errors(task, s, d))
        for term, values in task.reward_terms_last.items():  # each term, before the total is clipped
            keep("reward", float(np.abs(values[s] - values[d]).max()), term)
            terms_seen.add(term)
        for group, layout in layouts.items():
            err = np.abs(reps[group].act(1, obs[group][s].astype(np.float64)) - obs[group][d])
            keep(group, *_worst_field(layout, err))
    errors = [GroupError(g, *worst[g]) for g in ("policy", "privileged", "koopman", "dynamics", "reward")]
    return SymmetryReport(task_name, robot, n, steps, errors, compared, mismatches, frozenset(terms_seen))
