"""``skoop report RUNS... --out DIR``: Markdown tables in the paper's layout
(mean ± std over seeds) and PNG plots from run directories.

A RUNS argument is a run directory or any directory above run directories (a
sweep). Training curves come from each run's TensorBoard log; the evaluation
tables from the JSON that ``skoop eval``, ``skoop analyze`` and
``skoop sim2sim`` left in RUN_DIR/eval/ (missing ones are named, not invented).
Runs of one task and variant whose settings differ (an override such as
``koopman.predict_action=mean``) are reported apart, labelled with what differs.
"""

from __future__ import annotations

import json
import re
from collections import defaultdict
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from skoop.eval import paper as PAPER
from skoop.eval import plots
from skoop.eval.analyze import ANALYZE_FORMAT
from skoop.eval.evaluate import GAIT_WINDOW
from skoop.eval.metrics import format_mean_std
from skoop.rl.config import VARIANTS, flatten, from_dict, read_settings, to_dict
from skoop.rl.train import checkpointed_iterations

REWARD_TAG = "Training/mean_reward"
LENGTH_TAG = "Training/mean_episode_length"
# rsl-rl-lib logs these two against whole seconds of the run's wall time as well
REWARD_TIME_TAG = REWARD_TAG + "/time"
LENGTH_TIME_TAG = LENGTH_TAG + "/time"
SUCCESS_TAG = "episode/success"
TAGS = (REWARD_TAG, LENGTH_TAG, REWARD_TIME_TAG, LENGTH_TIME_TAG, SUCCESS_TAG)
# Settings that say how long, where or how a run ran, not what it learns: runs that differ only
# in these are seeds of one experiment.
RUN_ONLY = frozenset(
    ("seed", "env.seed", "run_dir", "iterations", "save_interval", "device", "torch_threads", "env.sim_threads")
    + ("koopman.save_replay",)
)
VARIANT_NAMED = frozenset(("algo", "koopman.kind"))  # the label's variant says these already


@dataclass
class RunRecord:
    path: Path
    task: str
    algo: str
    seed: int
    settings: dict[str, str] = field(default_factory=dict)  # the config as key -> value, defaults filled in
    label: str = ""  # the variant and, where runs of one variant differ, how (set by `label_runs`)
    results: dict[str, dict] = field(default_factory=dict)  # eval, eval_ood, analyze, sim2sim
    scalars: dict[str, tuple[np.ndarray, np.ndarray]] = field(default_factory=dict)


def find_runs(paths: list[Path]) -> list[Path]:
    """Run directories (holding config.yaml) at or below the given paths."""
    found: list[Path] = []
    for p in paths:
        if not p.exists():
            raise FileNotFoundError(f"{p} does not exist")
        if (p / "config.yaml").is_file():
            found.append(p)
        else:
            found += sorted(c.parent for c in p.rglob("config.yaml"))
    if not found:
        raise FileNotFoundError(f"no run directory (with config.yaml) under {', '.join(map(str, paths))}")
    return sorted(set(found))


# written at every iteration: where a later events file (a resume) starts
ITERATION_TAG = "Performance/learning_time"


def _events_files(run_dir: Path) -> list[Path]:
    """The run's TensorBoard files in the order they were written (the name's Unix time)."""

    def written(f: Path) -> tuple[int, str]:
        stamp = f.name.split(".")[3] if f.name.count(".") >= 3 else ""
        return (int(stamp) if stamp.isdigit() else 0, f.name)

    return sorted(run_dir.glob("events.out.tfevents.*"), key=written)


def merged_scalars(run_dir: Path, tags: tuple[str, ...] | None = None) -> dict[str, list[tuple[int, float, float]]]:
    """Each tag's (step, value, wall time) events, over all of the run's events files.

    A resumed run logs its iterations again from its checkpoint, so a later file replaces an
    earlier one's events from where it starts. The "/time" curves (steps: whole seconds of
    learning) restarted at 0 in runs resumed before checkpoints kept the learning time: those
    go on from the earlier file's time at the resume. (TensorBoard's own reader would drop
    the earlier file's time curve there, as it purges events that a lower step follows.)
    """
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    merged: dict[str, list[tuple[int, float, float]]] = {}
    for f in _events_files(run_dir):
        acc = EventAccumulator(str(f), size_guidance={"scalars": 0})
        acc.Reload()
        names = acc.Tags().get("scalars", [])
        own = {t: [(e.step, e.value, e.wall_time) for e in acc.Scalars(t)] for t in names}
        first_it = own[ITERATION_TAG][0][0] if own.get(ITERATION_TAG) else None
        # the earlier files' last iteration before this one starts, and its wall time
        earlier = [e for e in merged.get(ITERATION_TAG, []) if first_it is not None and e[0] < first_it]
        resumed_at = earlier[-1][2] if earlier else None
        for tag, events in own.items():
            before = merged.get(tag, [])
            if not before or not events:
                merged[tag] = before + events
            elif tag.endswith("/time"):
                if resumed_at is None:  # no iteration to place the resume at: the later file alone
                    merged[tag] = events
                    continue
                kept = [e for e in before if e[2] <= resumed_at + 1.0]  # written with that iteration
                offset = kept[-1][0] if kept and events[0][0] < kept[-1][0] else 0
                merged[tag] = kept + [(step + offset, v, w) for step, v, w in events]
            else:
                merged[tag] = [e for e in before if e[0] < events[0][0]] + events
    return merged if tags is None else {t: v for t, v in merged.items() if t in tags}


def read_scalars(run_dir: Path, tags: tuple[str, ...] = TAGS) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Each tag's (steps, values) arrays, over all of the run's events files (merged_scalars)."""
    out = {}
    for tag, events in merged_scalars(run_dir, tags).items():
        steps = np.array([e[0] for e in events])
        values = np.array([e[1] for e in events])
        # one value per step (a file may repeat one)
        uniq, last = np.unique(steps[::-1], return_index=True)
        out[tag] = (uniq, values[::-1][last])
    return out


# results whose numbers changed meaning: an older file is left out and its command listed again
RESULT_FORMATS = {"analyze": ANALYZE_FORMAT}


def load_record(run_dir: Path) -> RunRecord:
    cfg = read_settings(run_dir / "config.yaml", "the run's config")
    rec = RunRecord(run_dir, cfg["task"], cfg["algo"], int(cfg["seed"]), settings=_settings(cfg), label=cfg["algo"])
    for name in ("eval", "eval_ood", "analyze", "sim2sim", "checkpoints"):  # checkpoints: scripts/checkpoint-curve
        path = run_dir / "eval" / f"{name}.json"
        if path.is_file():
            result = json.loads(path.read_text())
            if result.get("format", 1) >= RESULT_FORMATS.get(name, 1):
                rec.results[name] = result
    rec.scalars = read_scalars(run_dir)
    return rec


def _settings(cfg: dict) -> dict[str, str]:
    """A run's config as flat key -> value, with the defaults of settings its skoop did not
    have yet filled in (so that runs written before a setting existed compare as its default)."""
    try:
        cfg = to_dict(from_dict(cfg))
    except (KeyError, TypeError, ValueError):  # a setting since removed: compare what was written
        pass
    return dict(item.split("=", 1) for item in flatten(cfg))


def _applies(algo: str, key: str) -> bool:
    """Whether a setting can change what a run of this variant learns (the Koopman settings
    only where there is a Koopman model, the predicted latent's only where it is predicted)."""
    variant = VARIANTS.get(algo)
    if variant is None or not key.startswith("koopman."):
        return True
    return variant.koopman is not None and (key != "koopman.predict_action" or variant.predict)


def label_runs(records: list[RunRecord]) -> None:
    """Label each run by its variant and, where the runs of a task differ in settings (other
    than RUN_ONLY) that apply to it, by its values of them: "skoop (koopman.predict_action=mean)"."""
    by_task: dict[str, list[RunRecord]] = defaultdict(list)
    for r in records:
        by_task[r.task].append(r)
    for rs in by_task.values():
        keys = sorted({k for r in rs for k in r.settings} - RUN_ONLY - VARIANT_NAMED)
        differ = [k for k in keys if len({r.settings.get(k) for r in rs if _applies(r.algo, k)}) > 1]
        for r in rs:
            own = [f"{k}={r.settings.get(k)}" for k in differ if _applies(r.algo, k)]
            r.label = r.algo + (f" ({', '.join(own)})" if own else "")


def _get(d: dict | None, *keys):
    for k in keys:
        if not isinstance(d, dict) or k not in d:
            return None
        d = d[k]
    return d


def _cell(records: list[RunRecord], *keys, scale: float = 1.0, digits: int = 3) -> str:
    values = [_get(r.results, *keys) for r in records]
    values = [np.nan if v is None else float(v) * scale for v in values]
    return format_mean_std(values, digits)


def _expected(r: RunRecord) -> list[tuple[str, str]]:
    """(command line tail, result name) of what the report can show for a run."""
    out = [("eval", "eval")]
    variant = VARIANTS.get(r.algo)
    if variant is not None and variant.koopman is not None:
        out.append(("analyze", "analyze"))
    if r.task == "push-door":
        out.append(("eval --ood", "eval_ood"))
    if r.task == "stand-dance" and r.algo == "skoop":  # the paper's Table V is SKooP's; others where measured
        out.append(("sim2sim", "sim2sim"))
    return out


def _iterations(r: RunRecord) -> str:
    """Iterations trained: from the checkpoint, or the curves of a run kept without one."""
    try:
        done = checkpointed_iterations(r.path)
    except ValueError:
        return "?"
    if done == 0 and REWARD_TAG in r.scalars:
        done = int(r.scalars[REWARD_TAG][0][-1]) + 1
    return str(done)


def _sides(records: list[RunRecord], *keys, scale: float = 1.0, digits: int = 3) -> str:
    """ "right / left" cells of an evaluation value."""
    right = _cell(records, "eval", "sides", "right", *keys, scale=scale, digits=digits)
    left = _cell(records, "eval", "sides", "left", *keys, scale=scale, digits=digits)
    return f"{right} / {left}"


def _order(algos: dict[str, list[RunRecord]]) -> list[str]:
    """Labels in the order of VARIANTS, a variant's differing runs by label."""
    known = list(VARIANTS)
    return sorted(algos, key=lambda a: (known.index(algos[a][0].algo) if algos[a][0].algo in known else len(known), a))


def _file_name(label: str) -> str:
    """A label as part of a file name: "skoop (koopman.predict_action=mean)" -> "skoop_koopman.predict_action-mean"."""
    return re.sub(r"_+", "_", re.sub(r"[^A-Za-z0-9.-]", "_", label.replace("=", "-"))).strip("_")


def _table(header: list[str], rows: list[list[str]]) -> list[str]:
    return ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)] + ["| " + " | ".join(r) + " |" for r in rows]


def _final(r: RunRecord, tag: str) -> float:
    return float(r.scalars[tag][1][-1]) if tag in r.scalars else np.nan


def _training_plots(task: str, order: list[str], algos, out: Path) -> list[str]:
    """Return and episode length against iterations and against wall time (the paper's Fig. 4)."""
    md = []
    for tag, time_tag, name, what in (
        (REWARD_TAG, REWARD_TIME_TAG, "reward", "mean return (clipped reward sum)"),
        (LENGTH_TAG, LENGTH_TIME_TAG, "length", "mean episode length [steps]"),
    ):
        pngs = []
        for t, suffix, xlabel, grid in ((tag, "", "iteration", False), (time_tag, "_time", "wall time [s]", True)):
            curves = {a: [r.scalars[t] for r in algos[a] if t in r.scalars] for a in order}
            if any(curves.values()):
                png = out / f"{task}_{name}{suffix}.png"
                pngs.append(plots.curves_with_bands(curves, png, f"{task}: {what}", xlabel, what, grid))
        md += [" ".join(f"![{name} curves]({png.name})" for png in pngs), ""] if pngs else []
    return md


def _checkpoint_plots(task: str, order: list[str], algos, out: Path) -> list[str]:
    """What each checkpoint does (scripts/checkpoint-curve's eval/checkpoints.json), against
    iterations: the runs evaluated under the first such run's settings."""
    first = next((r.results["checkpoints"] for a in order for r in algos[a] if "checkpoints" in r.results), None)
    if first is None:
        return []
    settings = first["settings"]

    def alike(r: RunRecord) -> bool:
        return r.results.get("checkpoints", {}).get("settings") == settings

    def series(r: RunRecord, key: str) -> tuple[np.ndarray, np.ndarray]:
        rows = r.results["checkpoints"]["checkpoints"]
        return np.array([row["iteration"] for row in rows]), np.array([row[key] for row in rows])

    md = []
    for key, name, what in (
        ("mean_travel_m", "travel", "forward travel per episode [m]"),
        ("mean_length_s", "episode", "episode length [s]"),
    ):
        curves = {a: [series(r, key) for r in algos[a] if alike(r)] for a in order}
        title = f"{task}, each checkpoint in eval: {' '.join(settings['overrides']) or 'the training settings'}"
        png = plots.curves_with_bands(curves, out / f"{task}_checkpoints_{name}.png", title, "iteration", what)
        md.append(f"![checkpoints: {name}]({png.name})")
    n = sum(alike(r) for rs in algos.values() for r in rs)
    return [
        "### Each checkpoint (`scripts/checkpoint-curve`)",
        "",
        f"{n} run(s) evaluated checkpoint by checkpoint: {settings['episodes']} episodes, side {settings['side']}, "
        f"seed {settings['seed']}, settings `{' '.join(settings['overrides']) or 'as trained'}`.",
        "",
        " ".join(md),
        "",
    ]


def report(paths: list[Path], out: Path, paper: bool = False) -> Path:
    """Write out/report.md and its PNGs; returns the Markdown's path. With
    `paper`, the paper's published numbers (eval/paper.py) stand beside ours."""
    records = [load_record(p) for p in find_runs(paths)]
    label_runs(records)
    out.mkdir(parents=True, exist_ok=True)
    by_task: dict[str, dict[str, list[RunRecord]]] = defaultdict(lambda: defaultdict(list))  # task, label
    for r in records:
        by_task[r.task][r.label].append(r)
    md = [
        "# skoop report",
        "",
        f"{len(records)} run(s); mean ± std over seeds (population std); n/a: not measured for any seed.",
        "",
    ]
    missing = sorted(
        {f"`skoop {command} {r.path}`" for r in records for command, key in _expected(r) if key not in r.results}
    )
    for task, algos in sorted(by_task.items()):
        order = _order(algos)
        md += [f"## {task}", ""]
        # training
        rows = []
        for a in order:
            rs = algos[a]
            iters = [_iterations(r) for r in rs]
            minutes = [r.scalars[REWARD_TIME_TAG][0][-1] / 60 if REWARD_TIME_TAG in r.scalars else np.nan for r in rs]
            rows.append(
                [
                    a,
                    ", ".join(str(r.seed) for r in rs),
                    "/".join(sorted(set(iters))),
                    format_mean_std([_final(r, REWARD_TAG) for r in rs]),
                    format_mean_std([_final(r, LENGTH_TAG) for r in rs]),
                    format_mean_std(minutes),
                ]
            )
        header = ["variant", "seeds", "iterations", "final mean return", "final episode length", "wall time [min]"]
        md += ["### Training", ""] + _table(header, rows) + [""]
        md += _training_plots(task, order, algos, out)
        md += _checkpoint_plots(task, order, algos, out)
        # evaluation
        if any("eval" in r.results for rs in algos.values() for r in rs):
            if task == "push-door":
                header = [
                    "variant",
                    "SR right [%]",
                    "SR left [%]",
                    "SI [%]",
                    "TTC right / left [s]",
                    "CoT right / left (successes)",
                    "OOD SR right [%]",
                    "OOD SR left [%]",
                    "OOD SI [%]",
                ]
                rows = [
                    [
                        a,
                        _cell(algos[a], "eval", "sides", "right", "success_rate", scale=100),
                        _cell(algos[a], "eval", "sides", "left", "success_rate", scale=100),
                        _cell(algos[a], "eval", "symmetry_index"),
                        _sides(algos[a], "time_to_completion_s"),
                        _sides(algos[a], "cost_of_transport_success"),
                        _cell(algos[a], "eval_ood", "sides", "right", "success_rate", scale=100),
                        _cell(algos[a], "eval_ood", "sides", "left", "success_rate", scale=100),
                        _cell(algos[a], "eval_ood", "symmetry_index"),
                    ]
                    for a in order
                ]
                if paper:  # Table I: no TTC or CoT there
                    rows += [
                        [f"{a} (paper)", *sr[:3], "n/a", "n/a", *sr[3:]]
                        for a, sr in PAPER.PUSH_DOOR.items()
                        if a in algos
                    ]
            else:
                header = ["variant", "return right", "return left", "MSE v_xy", "MSE w_z"]
                rows = [
                    [
                        a,
                        _cell(algos[a], "eval", "sides", "right", "mean_return"),
                        _cell(algos[a], "eval", "sides", "left", "mean_return"),
                        _cell(algos[a], "eval", "sides", "right", "tracking_mse_v_xy"),
                        _cell(algos[a], "eval", "sides", "right", "tracking_mse_w_z"),
                    ]
                    for a in order
                ]
            md += ["### Evaluation (`skoop eval`)", ""] + _table(header, rows) + [""]
            if task == "stand-dance":
                header = ["variant", "phase MAE [rad]", "Δθ [rad]", "Δθ_diff [rad]", "envs in window"]
                rows = [
                    [a]
                    + [_sides(algos[a], "gait", k) for k in ("phase_mae", "delta_theta", "delta_theta_diff", "envs")]
                    for a in order
                ]
                if paper:  # Table II, its five seeds' mean over both turns
                    header += ["paper: phase MAE", "paper: Δθ", "paper: Δθ_diff"]
                    rows = [row + list(PAPER.GAIT.get(a, ("n/a",) * 3)) for a, row in zip(order, rows, strict=True)]
                md += (
                    ["### Gait (rear hip pitch and knee, steady-state window), right turn / left turn", ""]
                    + _table(header, rows)
                    + [""]
                )
                for a in order:
                    r0 = next((r for r in algos[a] if (r.path / "eval" / "gait_right.npz").is_file()), None)
                    if r0 is not None:
                        d = np.load(r0.path / "eval" / "gait_right.npz")
                        env = int(d["complete"][0]) if len(d["complete"]) else 0
                        start, stop = _get(r0.results, "eval", "sides", "right", "gait", "window_steps") or GAIT_WINDOW
                        window = (int(start), int(stop))
                        png = plots.joint_angles(
                            d["traces"][env],
                            [str(j) for j in d["joints"]],
                            float(d["dt"]),
                            window,
                            out / f"{task}_{_file_name(a)}_joint_angles.png",
                            f"{task} / {a} (seed {r0.seed}): rear legs, env {env}",
                        )
                        md += [f"![{a} joint angles]({png.name})", ""]
        # Koopman analysis
        koop = [a for a in order if any("analyze" in r.results for r in algos[a])]
        if koop:
            header = [
                "variant",
                "\\|λ(A)\\|max",
                "\\|λ\\| of the invariant mode",
                "κ(C)",
                "κ controllable part",
                "rank(C)/n",
            ]
            rows = [
                [
                    a,
                    _cell(algos[a], "analyze", "spectral_radius", digits=4),
                    _cell(algos[a], "analyze", "invariant_mode", "abs", digits=4),
                    _cell(algos[a], "analyze", "controllability", "cond"),
                    _cell(algos[a], "analyze", "controllability", "cond_rank"),
                    _cell(algos[a], "analyze", "controllability", "rank_fraction"),
                ]
                for a in koop
            ]
            if paper:  # Table III, by autoencoder kind
                header += ["paper: \\|λ(A)\\|max", "paper: κ(C)", "paper: rank(C)/n"]
                rows = [
                    row
                    + list(
                        PAPER.KOOPMAN.get((task, str(VARIANTS[a].koopman)), ("n/a",) * 3)
                        if a in VARIANTS
                        else ("n/a",) * 3
                    )
                    for a, row in zip(koop, rows, strict=True)
                ]
            md += (
                ["### Koopman model (`skoop analyze`)", "", "κ(C) is ∞ when rank(C) < n.", ""]
                + _table(header, rows)
                + [""]
            )
            # prediction errors per side, as the paper's Table IV (state errors in the state's units)
            header = [
                "variant",
                "trajectories",
                "reconstruction",
                "1-step latent",
                "H-step state",
                "window state",
                "inv. mode removed",
                "inv. mode only",
            ]
            rows = []
            for a in koop:
                for side in ("right", "left", "right_mirrored"):
                    if all(_get(r.results, "analyze", "prediction", side) is None for r in algos[a]):
                        continue
                    rows.append(
                        [a, side.replace("_", " ")]
                        + [
                            _cell(algos[a], "analyze", "prediction", side, k)
                            for k in ("reconstruction", "latent_one_step", "state_h_step", "state_window")
                        ]
                        + [_cell(algos[a], "analyze", "invariant_mode", side, k) for k in ("removed", "only")]
                    )
            md += ["Mean squared prediction errors, states in their own units:", ""] + _table(header, rows) + [""]
            if paper and task == "push-door":
                kinds = sorted({str(VARIANTS[algos[a][0].algo].koopman) for a in koop})
                metrics = list(PAPER.PUSH_DOOR_PREDICTION["ecdae"])
                rows = [[k] + [PAPER.PUSH_DOOR_PREDICTION[k].get(c, "n/a") for c in metrics] for k in kinds]
                md += ["The paper's Table IV (push door, 5 seeds, H = 5):", ""]
                md += _table(["autoencoder", *metrics], rows) + [""]
            series = []
            for a in koop:
                r0 = next(r for r in algos[a] if "analyze" in r.results)
                ev = r0.results["analyze"]["eigenvalues"]
                series.append((f"{a} (seed {r0.seed})", np.asarray(ev["real"]) + 1j * np.asarray(ev["imag"])))
            png = plots.eigenvalues(series, out / f"{task}_eigenvalues.png", f"{task}: eigenvalues of A")
            md += [f"![eigenvalues]({png.name})", ""]
        # sim-to-sim
        s2s = [a for a in order if any("sim2sim" in r.results for r in algos[a])]
        if s2s:
            md += [
                "### Sim-to-sim tracking MSE (`skoop sim2sim`): v_xy / w_z (episodes survived)",
                "",
                "A policy that falls early is tracked over fewer steps: read the MSE with the survival.",
                "",
            ]
            first = next(r for a in s2s for r in algos[a] if "sim2sim" in r.results).results["sim2sim"]["grid"]
            have = {a: [r for r in algos[a] if "sim2sim" in r.results] for a in s2s}  # seeds measured
            columns = [
                a if len(have[a]) == len(algos[a]) else f"{a} ({len(have[a])}/{len(algos[a])} seeds)" for a in s2s
            ]
            for simulation, grid in first.items():
                conds = [c for c in grid if c != "settings"]
                rows = [
                    [c]
                    + [
                        f"{_cell(have[a], 'sim2sim', 'grid', simulation, c, 'mse_v_xy')} / "
                        f"{_cell(have[a], 'sim2sim', 'grid', simulation, c, 'mse_w_z')}"
                        f" ({_cell(have[a], 'sim2sim', 'grid', simulation, c, 'survived', scale=100, digits=2)} %)"
                        for a in s2s
                    ]
                    for c in conds
                ]
                header = ["condition"] + columns
                if paper and "skoop" in s2s:  # Table V: SKooP in its training simulator and in MuJoCo
                    engine = "isaac gym" if simulation == "training" else "mujoco"
                    header.append(f"paper: skoop in {'Isaac Gym' if engine == 'isaac gym' else 'MuJoCo'}")
                    for row, c in zip(rows, conds, strict=True):
                        cell = PAPER.SIM2SIM.get(c, {}).get(engine)
                        row.append(f"{cell[0]} / {cell[1]}" if cell else "n/a")
                md += [f"{simulation} simulation", ""] + _table(header, rows) + [""]
    if missing:
        md += (
            [
                "## Not measured yet",
                "",
                "These runs have no evaluation results, or ones an older skoop wrote in other units; run:",
                "",
            ]
            + [f"- {m}" for m in missing]
            + [""]
        )
    path = out / "report.md"
    path.write_text("\n".join(md))
    return path
