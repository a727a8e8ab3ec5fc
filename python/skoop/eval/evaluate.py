"""``skoop eval RUN_DIR``: the paper's per-run evaluation.

- push-door: success rate, time to completion and cost of transport on the
  right (training) door and the left (mirrored) door, and the symmetry index
  between them; ``--ood`` adds +-15 deg to the initial roll, pitch and yaw.
- stand-dance: commands v = 0 with the heading target turning by +pi/2 at the
  start and again every 10 s (the mirrored task turns by -pi/2), the mean
  return, command-tracking MSE,
  and the rear-leg gait metrics over the steady-state window [100, 500) steps,
  with a plot of the rear-leg joint angles (left vs right).
- walk-slope and walk-flat: the training command distribution (or fixed
  commands: ``env.commands.fixed=VX,VY,HEADING_OFFSET``), mean return,
  tracking MSE and forward travel.

Results go to RUN_DIR/eval/ (JSON, plots, the gait traces).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from skoop.envs import LeggedTask
from skoop.eval import metrics, plots
from skoop.eval.run import LoadedRun, eval_env_config, load_run, run_episodes, save_json, sides_to_run
from skoop.robots import RobotSpec, get_robot

#: stand-dance evaluation commands: v_x, v_y, heading offset (the reference's play setting)
STAND_DANCE_COMMANDS = (0.0, 0.0, math.pi / 2)


def fixed_commands(commands: tuple[float, float, float]) -> str:
    """The env setting that fixes the commands to v_x, v_y and a heading offset."""
    return f"env.commands.fixed={','.join(map(str, commands))}"


def command_overrides(task: str) -> list[str]:
    """The evaluation commands of a task as env settings (stand-dance's fixed turn)."""
    return [fixed_commands(STAND_DANCE_COMMANDS)] if task == "stand-dance" else []


GAIT_WINDOW = (100, 500)  # steps; the reference's steady-state window
GAIT_JOINTS = ("thigh", "calf")  # rear hip pitch and knee
COT_MIN_TRAVEL = 0.5  # m of forward travel for an episode's cost of transport to count


@dataclass
class GaitRecorder:
    """Rear-leg joint angles of each env's first episode, indexed by the
    episode's step (state 0 is the reset state), up to the window's end."""

    joint_index: dict[str, int]  # "RL_thigh" -> column of task.joint_pos
    steps: int
    # sized at the first call: (envs, steps, joints), NaN where not reached
    traces: np.ndarray = field(default_factory=lambda: np.zeros((0, 0, 0)))
    filled: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))  # states recorded per env
    first: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=bool))  # still in its first episode

    @classmethod
    def for_robot(cls, robot: RobotSpec, steps: int) -> GaitRecorder:
        names = list(robot.joint_names)
        return cls({f"{leg}_{j}": names.index(f"{leg}_{j}") for leg in ("RL", "RR") for j in GAIT_JOINTS}, steps)

    def __call__(self, task: LeggedTask, actions: np.ndarray) -> None:
        n = task.num_envs
        if len(self.traces) != n:
            self.traces = np.full((n, self.steps, len(self.joint_index)), np.nan)
            self.filled = np.zeros(n, dtype=np.int64)
            self.first = np.ones(n, dtype=bool)
        step = task.episode_step
        self.first &= ~((step == 0) & (self.filled > 0))  # back at step 0: a second episode began
        idx = np.flatnonzero(self.first & (step < self.steps))
        self.traces[idx, step[idx]] = task.joint_pos[idx][:, list(self.joint_index.values())]
        self.filled[idx] = step[idx] + 1

    def complete(self) -> np.ndarray:
        return np.flatnonzero(self.filled >= self.steps)

    def metrics(self, lag: int, window: tuple[int, int]) -> dict:
        """Gait metrics per joint kind, averaged over the envs whose first
        episode covered the window, then over hip pitch and knee."""
        envs = self.complete()
        out: dict = {"envs": len(envs)}
        if not len(envs):
            return out
        per_joint = {}
        names = list(self.joint_index)
        a, b = window
        for j in GAIT_JOINTS:
            left, right = names.index(f"RL_{j}"), names.index(f"RR_{j}")
            rows = [metrics.gait_metrics(self.traces[e, a:b, left], self.traces[e, a:b, right], lag) for e in envs]
            per_joint[j] = {k: float(np.mean([r[k] for r in rows])) for k in rows[0]}
        out["per_joint"] = per_joint
        for k in ("phase_mae", "delta_theta", "delta_theta_diff"):
            out[k] = float(np.mean([per_joint[j][k] for j in GAIT_JOINTS]))
        return out


def summarize(task: LeggedTask, outcomes: dict[str, np.ndarray]) -> dict:
    """Per-side numbers from the episodes' outcomes."""
    n = len(outcomes["length"])
    out: dict = {
        "episodes": n,
        "mean_return": float(np.mean(outcomes["return"])),
        "std_return": float(np.std(outcomes["return"])),
        "mean_length_s": float(np.mean(outcomes["length"]) * task.dt),
        "std_length_s": float(np.std(outcomes["length"]) * task.dt),
        "mean_travel_m": float(np.mean(outcomes["travel"])),
    }
    duration = outcomes["length"] * task.dt
    # per-episode CoT explodes for episodes that barely move: only those that travelled count
    moved = outcomes["travel"] >= COT_MIN_TRAVEL
    cot = np.where(
        moved, metrics.cost_of_transport(outcomes["mean_power"], duration, outcomes["mass"], outcomes["travel"]), np.nan
    )
    out["cost_of_transport"] = metrics.mean_std(cot)[0]
    out["cost_of_transport_episodes"] = int(moved.sum())
    # why the episodes ended: the share each termination term (or the time-out) ended, several may at once
    out["ended_by"] = {
        k.removeprefix("ended_by_"): float(np.mean(v)) for k, v in outcomes.items() if k.startswith("ended_by_")
    }
    if "mean_v_xy_sq_error" in outcomes:
        w = outcomes["length"] / outcomes["length"].sum()  # per-step MSE over all steps
        out["tracking_mse_v_xy"] = float(np.sum(w * outcomes["mean_v_xy_sq_error"]))
        out["tracking_mse_w_z"] = float(np.sum(w * outcomes["mean_w_z_sq_error"]))
    if "success" in outcomes:
        ok = outcomes["success"] > 0
        out["success_rate"] = float(np.mean(ok))
        out["success_rate_se"] = float(
            np.sqrt(out["success_rate"] * (1 - out["success_rate"]) / n)
        )  # binomial standard error
        out["time_to_completion_s"] = float(np.mean(outcomes["time_to_open"][ok])) if ok.any() else math.nan
        # the reference's: the successful episodes' whole length
        out["episode_length_success_s"] = float(np.mean(outcomes["length"][ok]) * task.dt) if ok.any() else math.nan
        # the door's headline CoT, over successful episodes as in the reference
        out["cost_of_transport_success"] = metrics.mean_std(cot[ok])[0] if ok.any() else math.nan
        out["cost_of_transport_success_episodes"] = int((ok & moved).sum())
        out["mean_door_angle"] = float(np.mean(outcomes["door_angle"]))
    return out


def evaluate(
    run_dir: Path,
    side: str = "both",
    ood: bool = False,
    episodes: int = 64,
    num_envs: int = 32,
    seed: int = 0,
    overrides: Sequence[str] = (),
    progress: Callable[[str], None] | None = print,
    run: LoadedRun | None = None,
    gait_window: tuple[int, int] | None = None,
) -> dict:
    """Evaluate a run; writes RUN_DIR/eval/eval[_ood].json and returns its content.
    `gait_window` defaults to GAIT_WINDOW."""
    gait_window = GAIT_WINDOW if gait_window is None else gait_window
    if episodes < 1:
        raise ValueError(f"--episodes must be at least 1, got {episodes}")
    if num_envs < 1:
        raise ValueError(f"--num-envs must be at least 1, got {num_envs}")
    if not 0 <= gait_window[0] < gait_window[1]:
        raise ValueError(f"the gait window must be steps [start, end) with 0 <= start < end, got {gait_window}")
    run = run or load_run(run_dir)
    lag = metrics.half_period_steps(LeggedTask.gait_frequency, run.policy_dt)
    if run.cfg.task == "stand-dance" and gait_window[1] - gait_window[0] <= lag:
        raise ValueError(f"the gait window {gait_window} must be longer than the half-period lag of {lag} steps")
    num_envs = min(num_envs, episodes)
    per_env = math.ceil(episodes / num_envs)
    result: dict = {
        **run.identity(),
        "ood": ood,
        "episodes_per_side": per_env * num_envs,
        "eval_seed": seed,
        "sides": {},
    }
    out_dir = run.run_dir / "eval"
    suffix = "_ood" if ood else ""
    overrides = command_overrides(run.cfg.task) + list(overrides)
    sides = sides_to_run(eval_env_config(run.cfg, 1, seed, overrides=overrides), side)
    if side == "both" and len(sides) == 1 and progress:
        progress(f"[eval] {run.cfg.task}'s mirrored task is the task itself: evaluating one side")
    for s in sides:
        if progress:
            progress(
                f"[eval] {run.label}: {s} side{' (OOD start)' if ood else ''}, "
                f"{per_env * num_envs} episodes in {num_envs} envs"
            )
        env_cfg = eval_env_config(run.cfg, num_envs, seed, mirrored=s == "left", ood=ood, overrides=overrides)
        recorder = (
            GaitRecorder.for_robot(get_robot(run.cfg.robot), gait_window[1]) if run.cfg.task == "stand-dance" else None
        )
        task, outcomes = run_episodes(run, env_cfg, per_env, recorder, _every_tenth(progress))
        summary = summarize(task, outcomes)
        if recorder is not None:
            summary["gait"] = recorder.metrics(lag, gait_window) | {"lag_steps": lag, "window_steps": list(gait_window)}
            out_dir.mkdir(parents=True, exist_ok=True)
            np.savez_compressed(
                out_dir / f"gait_{s}{suffix}.npz",
                traces=recorder.traces,
                complete=recorder.complete(),
                joints=np.array(list(recorder.joint_index)),
                dt=task.dt,
            )
            env = int(recorder.complete()[0]) if len(recorder.complete()) else 0
            plots.joint_angles(
                recorder.traces[env],
                list(recorder.joint_index),
                task.dt,
                gait_window,
                out_dir / f"joint_angles_{s}{suffix}.png",
                f"{run.label}, {s} turn, env {env}",
            )
        result["sides"][s] = summary
    if set(result["sides"]) == {"right", "left"} and "success_rate" in result["sides"]["right"]:
        result["symmetry_index"] = metrics.symmetry_index(
            result["sides"]["right"]["success_rate"], result["sides"]["left"]["success_rate"]
        )
    save_json(result, out_dir / f"eval{suffix}.json")
    return result


def _every_tenth(progress):
    if progress is None:
        return None
    last = [0]

    def report(message: str) -> None:
        last[0] += 1
        if last[0] % 10 == 0:
            progress(message)

    return report


def _num(x: float, fmt: str) -> str:
    return "n/a" if x is None or not math.isfinite(x) else format(x, fmt)


def format_result(result: dict) -> str:
    """A few readable lines for the terminal."""
    lines = [
        f"{result['task']} / {result['algo']} (seed {result['seed']}, {result['checkpoint']}, "
        f"{result['episodes_per_side']} episodes per side{', OOD start' if result['ood'] else ''})"
    ]
    for s, r in result["sides"].items():
        parts = [f"return {r['mean_return']:.3f}", f"length {r['mean_length_s']:.1f} s"]
        if "success_rate" in r:
            parts += [
                f"SR {100 * r['success_rate']:.1f} % (s.e. {100 * r['success_rate_se']:.1f}, {r['episodes']} episodes)",
                f"TTC {_num(r['time_to_completion_s'], '.2f')} s",
                f"CoT {_num(r['cost_of_transport_success'], '.3f')} "
                f"({r['cost_of_transport_success_episodes']} successes that travelled >= {COT_MIN_TRAVEL} m)",
            ]
        if "tracking_mse_v_xy" in r:
            parts += [f"MSE v_xy {r['tracking_mse_v_xy']:.4f}", f"w_z {r['tracking_mse_w_z']:.4f}"]
        ended = {k: v for k, v in r.get("ended_by", {}).items() if v > 0 and not k.startswith("contact_")}
        if ended:
            parts.append(
                "ended by " + ", ".join(f"{k} {100 * v:.0f} %" for k, v in sorted(ended.items(), key=lambda kv: -kv[1]))
            )
        if "gait" in r and r["gait"]["envs"]:
            g = r["gait"]
            parts += [
                f"phase MAE {g['phase_mae']:.3f}",
                f"dtheta {g['delta_theta']:.3f}",
                f"dtheta_diff {g['delta_theta_diff']:.3f} ({g['envs']} envs)",
            ]
        elif "gait" in r:
            parts.append("gait: no episode lasted the window")
        lines.append(f"  {s:>5}: " + ", ".join(parts))
    if "symmetry_index" in result:
        lines.append(f"  SI {_num(result['symmetry_index'], '.1f')} %")
    return "\n".join(lines)
