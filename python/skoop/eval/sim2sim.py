"""``skoop sim2sim RUN_DIR``: the robustness grid of paper Table V.

Command tracking of stand-dance (v = 0, the heading target turning by +pi/2
every 10 s) under one changed condition at a time: friction 0.4 and 1.0, base
mass +0.5 kg, pushes of 0.3 m/s, joint armature 0.002 and 0.005, next to the
nominal physics (randomisation off, so only the named condition changes). Each
condition runs in three simulations:

- ``training``: the run's own simulator settings;
- ``different``: a deliberately different one, 0.002 s steps with RK4, an
  elliptic friction cone, the CG solver with more iterations and a higher
  impedance ratio (stiffer friction), the control period and the actuation lag
  kept in seconds;
- ``bullet``: a second physics engine, PyBullet (envs/bullet.py: rigid
  contacts, no armature, the same observations, actions, PD law and lags), as
  the paper went from Isaac Gym to MuJoCo. Needs the ``bullet`` extra; the
  armature conditions do not apply there.
"""

from __future__ import annotations

import importlib.util
from collections.abc import Callable
from pathlib import Path

import numpy as np

from skoop.eval.evaluate import STAND_DANCE_COMMANDS, fixed_commands
from skoop.eval.run import LoadedRun, eval_env_config, load_run, run_episodes, save_json

CONDITIONS: dict[str, list[str]] = {
    "nominal": [],
    "friction 0.4": ["env.friction=0.4"],
    "friction 1.0": ["env.friction=1.0"],
    "mass +0.5 kg": ["env.added_mass=0.5"],
    "push 0.3 m/s": ["env.push_velocity=0.3"],
    "armature 0.002": ["env.armature=0.002"],
    "armature 0.005": ["env.armature=0.005"],
}
DIFFERENT_TIMESTEP = 0.002
DIFFERENT_PHYSICS = [
    "env.physics.integrator=RK4",
    "env.physics.cone=elliptic",
    "env.physics.solver=CG",
    "env.physics.iterations=100",
    "env.physics.ls_iterations=50",
    "env.physics.impratio=10",
]
SIMULATIONS = ("training", "different", "bullet")
#: conditions a simulation cannot express, and why
NOT_APPLICABLE = {"bullet": ({"armature 0.002", "armature 0.005"}, "Bullet has no joint armature")}
#: commands per task: v_x, v_y, heading offset added every resample
COMMANDS = {"stand-dance": STAND_DANCE_COMMANDS, "walk-slope": (0.3, 0.0, 0.0)}


def simulation_overrides(run: LoadedRun, simulation: str) -> list[str]:
    """The env.* settings of a simulation; `different` keeps the policy rate and lags in seconds."""
    if simulation == "training":
        return []
    if simulation == "bullet":
        return ["env.engine=bullet"]
    if simulation != "different":
        raise ValueError(f"unknown simulation {simulation!r}: {', '.join(SIMULATIONS)}")
    c = run.cfg.env.control
    decimation = int(round(run.policy_dt / DIFFERENT_TIMESTEP))
    lag = lambda substeps: max(1, int(round(substeps * run.timestep / DIFFERENT_TIMESTEP)))  # noqa: E731
    return [
        f"env.physics.timestep={DIFFERENT_TIMESTEP}",
        f"env.control.decimation={decimation}",
        f"env.control.swing_lag_substeps={lag(c.swing_lag_substeps)}",
        f"env.control.stance_lag_substeps={lag(c.stance_lag_substeps)}",
        *DIFFERENT_PHYSICS,
    ]


def sim2sim(
    run_dir: Path,
    num_envs: int = 16,
    seconds: float = 40.0,
    simulations: tuple[str, ...] | None = None,
    conditions: tuple[str, ...] | None = None,
    seed: int = 0,
    progress: Callable[[str], None] | None = print,
    run: LoadedRun | None = None,
) -> dict:
    """The tracking-MSE grid; writes RUN_DIR/eval/sim2sim.json. `simulations`
    default: all three, bullet where PyBullet is installed."""
    if num_envs < 1:
        raise ValueError(f"--num-envs must be at least 1, got {num_envs}")
    if not seconds > 0:
        raise ValueError(f"--seconds must be positive, got {seconds}")
    run = run or load_run(run_dir)
    if run.cfg.task not in COMMANDS:
        raise ValueError(
            f"sim2sim measures command tracking, which {run.cfg.task} has none of: use stand-dance or walk-slope"
        )
    names = list(CONDITIONS) if conditions is None else list(conditions)
    unknown = [c for c in names if c not in CONDITIONS]
    if unknown:
        raise ValueError(f"unknown conditions {unknown}; known: {list(CONDITIONS)}")
    if simulations is None:
        simulations = SIMULATIONS if importlib.util.find_spec("pybullet") else SIMULATIONS[:2]
        if "bullet" not in simulations and progress:
            progress("[sim2sim] PyBullet is not installed (pip install 'skoop[bullet]'): no second-engine column")
    for simulation in simulations:
        simulation_overrides(run, simulation)  # an unknown name fails before any episode runs
    vx, vy, turn = COMMANDS[run.cfg.task]
    common = [
        "env.randomization.enabled=false",
        f"env.episode_length_s={seconds}",
        fixed_commands((vx, vy, turn)),
        "env.commands.resample_s=10.0",
    ]
    result: dict = {
        **run.identity(),
        "episode_s": seconds,
        "envs": num_envs,
        "commands": {"v_x": vx, "v_y": vy, "heading_step_rad": turn, "every_s": 10.0},
        "grid": {},
    }
    for simulation in simulations:
        sim_over = simulation_overrides(run, simulation)
        result["grid"][simulation] = {"settings": sim_over}
        skip, why = NOT_APPLICABLE.get(simulation, (set(), ""))
        for name in names:
            if name in skip:
                result["grid"][simulation][name] = {"not_applicable": why}
                continue
            if progress:
                progress(f"[sim2sim] {run.label}: {simulation} simulation, {name}")
            env_cfg = eval_env_config(run.cfg, num_envs, seed, overrides=common + sim_over + CONDITIONS[name])
            task, out = run_episodes(run, env_cfg, 1)
            w = out["length"] / out["length"].sum()  # MSE over all steps of all envs
            result["grid"][simulation][name] = {
                "mse_v_xy": float(np.sum(w * out["mean_v_xy_sq_error"])),
                "mse_w_z": float(np.sum(w * out["mean_w_z_sq_error"])),
                "survived": float(np.mean(out["length"] >= task.max_episode_length)),
                "mean_length_s": float(np.mean(out["length"]) * task.dt),
            }
    save_json(result, run.run_dir / "eval" / "sim2sim.json")
    return result


def format_result(r: dict) -> str:
    lines = [
        f"{r['task']} / {r['algo']} (seed {r['seed']}, {r['checkpoint']}): "
        f"tracking MSE over {r['episode_s']:.0f} s episodes, {r['envs']} envs"
    ]
    for simulation, grid in r["grid"].items():
        lines.append(f"  {simulation} simulation        MSE v_xy    MSE w_z   survived   mean length")
        for name, g in grid.items():
            if name == "settings":
                continue
            if "not_applicable" in g:
                lines.append(f"    {name:<20} {'n/a (' + g['not_applicable'] + ')':>9}")
                continue
            lines.append(
                f"    {name:<20} {g['mse_v_xy']:>9.4f} {g['mse_w_z']:>10.4f} {100 * g['survived']:>9.0f} % "
                f"{g['mean_length_s']:>10.1f} s"
            )
    return "\n".join(lines)
