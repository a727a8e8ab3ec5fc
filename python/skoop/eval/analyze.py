"""``skoop analyze RUN_DIR``: the Koopman model of a run (paper Tables III-IV).

- |lambda(A)|_max, kappa(C) and rank(C)/n of C = [B, AB, ..., A^{n-1}B]
  (kappa infinite when rank(C) < n, with kappa of the controllable part beside);
- the eigenvalues of A on the unit circle (a PNG);
- reconstruction, 1-step latent, H-step and window-mean state MSE (state
  errors in the state's units, comparable between models) on trajectories of
  the trained policy in the training task ("right") and in the mirrored task
  ("left": the left door, the mirrored commands), and on the exact mirror
  image of the right trajectories;
- the invariant-mode ablation on each of those: the H-step MSE with the
  eigenvalue closest to |lambda| = 1 removed from A, and with only that mode kept.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from pathlib import Path

import numpy as np

from skoop.envs import LeggedTask
from skoop.eval import plots
from skoop.eval.evaluate import command_overrides
from skoop.eval.run import LoadedRun, eval_env_config, load_run, run_episodes, save_json, sides_to_run
from skoop.koopman import controllability, invariant_mode_ablation, mirror_windows, prediction_errors, spectrum, windows
from skoop.symmetry import C2


class StateRecorder:
    """Koopman states x_k, the actions u_k taken in them and episode-start
    flags, per env, for cutting windows that never cross an episode start."""

    def __init__(self) -> None:
        self.states: list[np.ndarray] = []
        self.actions: list[np.ndarray] = []
        self.starts: list[np.ndarray] = []

    def __call__(self, task: LeggedTask, actions: np.ndarray) -> None:
        self.states.append(task.last_obs["koopman"].astype(np.float64))
        self.actions.append(actions.astype(np.float64))
        self.starts.append(task.episode_step == 0)

    def windows(self, horizon: int) -> tuple[np.ndarray, np.ndarray]:
        """All (H+1)-state windows of every env's trajectory."""
        x, u, s = np.stack(self.states, 1), np.stack(self.actions, 1), np.stack(self.starts, 1)
        xs, us = [], []
        for e in range(x.shape[0]):
            try:
                w = windows(x[e], u[e], s[e], horizon)
            except ValueError:  # no window fits in this env's episodes
                continue
            xs.append(w[0])
            us.append(w[1])
        if not xs:
            raise ValueError(f"no episode lasted {horizon + 1} steps: nothing to measure predictions on")
        return np.concatenate(xs), np.concatenate(us)


#: 2: state errors in the state's own units, the ablation per side (1, unmarked: normalised units)
ANALYZE_FORMAT = 2


def analyze(
    run_dir: Path,
    episodes: int = 16,
    num_envs: int = 16,
    seed: int = 0,
    rtol: float | None = None,
    progress: Callable[[str], None] | None = print,
    run: LoadedRun | None = None,
) -> dict:
    """Analyse a run's Koopman model; writes RUN_DIR/eval/analyze.json and eigenvalues.png."""
    if episodes < 1:
        raise ValueError(f"--episodes must be at least 1, got {episodes}")
    run = run or load_run(run_dir)
    if run.koopman is None or run.normalizer is None:
        raise ValueError(f"{run.cfg.algo} has no Koopman model: analyze applies to the skoop-* variants")
    model, normalizer, horizon = run.koopman, run.normalizer, run.cfg.koopman.horizon
    spec = spectrum(model)
    ctrl = controllability(model, rtol)
    n = model.latent_dim
    result: dict = {
        "format": ANALYZE_FORMAT,
        **run.identity(),
        "latent_dim": n,
        "horizon": horizon,
        "spectral_radius": spec.spectral_radius,
        "controllability": {k: ctrl[k] for k in ("rank", "rank_fraction", "cond", "cond_rank", "tol")},
        "eigenvalues": {"real": spec.eigenvalues.real, "imag": spec.eigenvalues.imag},
        "prediction": {},
    }
    num_envs = max(1, min(num_envs, episodes))
    per_env = math.ceil(episodes / num_envs)
    overrides = command_overrides(run.cfg.task)
    data = {}
    for side in sides_to_run(eval_env_config(run.cfg, 1, seed, overrides=overrides), "both"):
        if progress:
            progress(f"[analyze] {run.label}: recording {per_env * num_envs} episodes, {side} side")
        recorder = StateRecorder()
        task, _ = run_episodes(
            run,
            eval_env_config(run.cfg, num_envs, seed, mirrored=side == "left", overrides=overrides),
            per_env,
            recorder,
        )
        data[side] = recorder.windows(horizon)
        result["prediction"][side] = dataclasses.asdict(prediction_errors(model, normalizer, *data[side])) | {
            "windows": len(data[side][0])
        }
    reps = task.representations(C2)
    mirrored = mirror_windows(*data["right"], reps["koopman"], reps["actions"])
    result["prediction"]["right_mirrored"] = dataclasses.asdict(prediction_errors(model, normalizer, *mirrored)) | {
        "windows": len(mirrored[0])
    }
    data["right_mirrored"] = mirrored
    result["invariant_mode"] = {}
    for side, windows_of_side in data.items():
        ab = invariant_mode_ablation(model, normalizer, *windows_of_side)
        result["invariant_mode"][side] = {"full": ab.full, "removed": ab.removed, "only": ab.only}
    result["invariant_mode"] |= {"eigenvalue": [ab.eigenvalue.real, ab.eigenvalue.imag], "abs": abs(ab.eigenvalue)}
    out = run.run_dir / "eval"
    plots.eigenvalues(
        [(f"{run.cfg.algo} (n={n})", spec.eigenvalues)], out / "eigenvalues.png", f"eigenvalues of A, {run.label}"
    )
    save_json(result, out / "analyze.json")
    return result


def format_result(r: dict) -> str:
    c, p, m = r["controllability"], r["prediction"], r["invariant_mode"]
    lines = [
        f"{r['task']} / {r['algo']} (seed {r['seed']}, {r['checkpoint']}): "
        f"latent n = {r['latent_dim']}, H = {r['horizon']}",
        f"  |lambda(A)|max {r['spectral_radius']:.4f}   kappa(C) {c['cond']:.3g} "
        f"(controllable part {c['cond_rank']:.3g})"
        f"   rank(C)/n {c['rank']}/{r['latent_dim']} = {c['rank_fraction']:.3f} (tol {c['tol']:.2g})",
        f"  invariant mode lambda = {m['eigenvalue'][0]:+.4f}{m['eigenvalue'][1]:+.4f}i (|lambda| {m['abs']:.4f})",
        "  MSE                  reconstruction   1-step latent   H-step state   window state   inv. removed"
        "   inv. only   windows",
    ]
    for side in ("right", "left", "right_mirrored"):
        if side not in p:
            lines.append(f"  {side:<20} (the mirrored task is the task itself)")
            continue
        e, ab = p[side], m[side]
        lines.append(
            f"  {side:<20} {e['reconstruction']:>14.4g} {e['latent_one_step']:>15.4g} {e['state_h_step']:>14.4g}"
            f" {e['state_window']:>14.4g} {ab['removed']:>14.4g} {ab['only']:>11.4g} {e['windows']:>9}"
        )
    return "\n".join(lines)
