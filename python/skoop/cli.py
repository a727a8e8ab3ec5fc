"""The ``skoop`` command."""

from __future__ import annotations

import argparse
import dataclasses
import importlib
import math
import os
import platform
import sys
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path


def cmd_info(args: argparse.Namespace) -> int:
    """Print versions and check that the native core loads."""
    from skoop import __version__, _native

    print(f"skoop {__version__} (native core {_native.__version__}: {_native.__file__})")
    print(f"python {platform.python_version()} on {platform.machine()}, {os.cpu_count()} CPUs")
    for dist in ["numpy", "torch", "mujoco", "rsl-rl-lib", "tensorboard"]:
        try:
            print(f"  {dist} {version(dist)}")
        except PackageNotFoundError:
            print(f"  {dist} not installed")
    return 0


def cmd_bench(args: argparse.Namespace) -> int:
    if args.threads:
        # read by the native thread pool on first use, so set before any call
        os.environ["RAYON_NUM_THREADS"] = str(args.threads)
    from skoop.bench import common

    suite = importlib.import_module(f"skoop.bench.{args.suite}")  # one of argparse's choices
    sizes = suite.Sizes.quick() if args.quick else suite.Sizes()
    for name in ("robot", "num_envs", "iterations", "device"):  # size options a suite may have
        value = getattr(args, name)
        if not value:
            continue
        if name not in {f.name for f in dataclasses.fields(sizes)}:
            raise ValueError(f"--{name.replace('_', '-')} does not apply to the {args.suite} benchmark")
        sizes = dataclasses.replace(sizes, **{name: (value,) if isinstance(getattr(sizes, name), tuple) else value})
    if args.config:
        if args.suite not in ("train", "ranks"):
            raise ValueError(f"--config does not apply to the {args.suite} benchmark")
        from skoop.rl.config import preset_overrides

        sizes = dataclasses.replace(sizes, preset=tuple(preset_overrides(Path(args.config))))
    progress = lambda m: print(m, file=sys.stderr, flush=True)  # noqa: E731
    results = suite.run(sizes, seed=args.seed, threads=args.threads, progress=progress)
    print(common.format_table(results))
    if args.json:
        with open(args.json, "w") as f:
            f.write(common.to_json(results, sizes))
        print(f"wrote {args.json}")
    return 0


def cmd_check_symmetry(args: argparse.Namespace) -> int:
    """Run the symmetry check on the real environment; exit 1 if it fails."""
    from skoop.envs.symmetry_check import check_symmetry

    report = check_symmetry(args.task, args.robot, pairs=args.pairs, steps=args.steps, seed=args.seed)
    print(report.table(args.tol))
    if report.ok(args.tol):
        print("the declared symmetry holds")
        return 0
    worst = report.worst()
    print(f"the declared symmetry does NOT hold: look at {worst.group} / {worst.worst} first")
    return 1


def cmd_train(args: argparse.Namespace) -> int:
    """Train a variant on a task (or resume a run)."""
    from skoop.rl.config import apply_overrides, default_config, preset_overrides
    from skoop.rl.train import load_config, train

    if args.resume:
        fixed = [
            f"--{flag.replace('_', '-')}"
            for flag in ("task", "algo", "robot", "num_envs", "seed", "run_dir", "config")
            if getattr(args, flag) is not None
        ]
        if fixed:
            raise ValueError(
                f"{', '.join(fixed)} cannot change on --resume: the run's config.yaml fixes them "
                "(--iterations, --device and key=value can)"
            )
        run_dir = Path(args.resume)
        cfg = load_config(run_dir)
        for flag in ("iterations", "device"):
            if getattr(args, flag) is not None:
                setattr(cfg, flag, getattr(args, flag))
        apply_overrides(cfg, args.overrides)
        return train(cfg, resume=run_dir)
    cfg = default_config(args.task or "stand-dance", args.algo or "skoop")
    if args.config:
        apply_overrides(cfg, preset_overrides(Path(args.config)))
    for flag in ("robot", "num_envs", "iterations", "seed", "device", "run_dir"):
        if getattr(args, flag) is not None:
            setattr(cfg, flag, getattr(args, flag))
    apply_overrides(cfg, args.overrides)
    return train(cfg)


def cmd_export(args: argparse.Namespace) -> int:
    """Write the run's actor as ONNX plus a JSON of its input layout and action scaling."""
    from skoop.rl.export import export

    onnx_path, json_path = export(Path(args.run_dir), Path(args.out) if args.out else None)
    print(f"wrote {onnx_path} and {json_path}")
    return 0


def _at_least(minimum: int):
    """An argparse type: an integer of at least `minimum` (a count: envs, episodes, ...)."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"must be an integer, got {text!r}") from None
        if value < minimum:
            raise argparse.ArgumentTypeError(f"must be at least {minimum}, got {value}")
        return value

    return parse


def _real(minimum: float, inclusive: bool):
    """An argparse type: a finite number above `minimum` (or at least it, with `inclusive`)."""

    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"must be a number, got {text!r}") from None
        if not math.isfinite(value) or value < minimum or (value == minimum and not inclusive):
            raise argparse.ArgumentTypeError(
                f"must be a finite number {'>=' if inclusive else '>'} {minimum:g}, got {text}"
            )
        return value

    return parse


def _pair(text: str) -> tuple[int, int]:
    try:
        a, b = (int(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected START,END in steps, got {text!r}") from None
    return a, b


def _list(kind):
    def parse(text: str) -> list:
        try:
            return [kind(v) for v in text.split(",") if v.strip()]
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a comma-separated list, got {text!r}") from None

    return parse


def cmd_eval(args: argparse.Namespace) -> int:
    """Success rate, TTC, CoT and SI (push-door); return, tracking and gait (others)."""
    from skoop.eval.evaluate import evaluate, format_result

    # with --json, stdout carries the JSON only
    say = (lambda m: print(m, file=sys.stderr, flush=True)) if args.json else print
    result = evaluate(
        Path(args.run_dir),
        side=args.side,
        ood=args.ood,
        episodes=args.episodes,
        num_envs=args.num_envs,
        seed=args.seed,
        overrides=args.overrides,
        gait_window=args.gait_window,
        progress=say,
    )
    if args.json:
        import json

        from skoop.eval.run import jsonable

        print(json.dumps(jsonable(result), indent=2, allow_nan=False))
    else:
        print(format_result(result))
    say(f"saved in {Path(args.run_dir) / 'eval'}")
    return 0


def cmd_analyze(args: argparse.Namespace) -> int:
    from skoop.eval.analyze import analyze, format_result

    result = analyze(Path(args.run_dir), episodes=args.episodes, num_envs=args.num_envs, seed=args.seed, rtol=args.rtol)
    print(format_result(result))
    print(f"saved in {Path(args.run_dir) / 'eval'} (analyze.json, eigenvalues.png)")
    return 0


def cmd_sim2sim(args: argparse.Namespace) -> int:
    from skoop.eval.sim2sim import format_result, sim2sim

    result = sim2sim(
        Path(args.run_dir),
        num_envs=args.num_envs,
        seconds=args.seconds,
        simulations=tuple(args.simulations) if args.simulations else None,
        conditions=args.conditions,
        seed=args.seed,
    )
    print(format_result(result))
    return 0


def cmd_sweep(args: argparse.Namespace) -> int:
    import yaml

    from skoop.eval.sweep import sweep

    out = Path(args.out) if args.out else Path("runs") / "sweep" / args.task
    params: dict[str, object] = {}
    for item in args.launcher_params:
        key, sep, raw = item.partition("=")
        if not sep or not key:
            raise ValueError(f"--launcher-param takes key=value, got {item!r}")
        params[key] = yaml.safe_load(raw)  # 600 -> int, gpu -> str, as in config files
    if params and args.launcher == "local":
        raise ValueError("--launcher-param applies to --launcher slurm or submitit-local")
    return sweep(
        args.task,
        args.algos,
        args.seeds,
        out,
        args.iterations,
        args.num_envs,
        args.jobs,
        args.overrides,
        launcher=args.launcher,
        launcher_params=params,
        config=Path(args.config) if args.config else None,
    )


def cmd_report(args: argparse.Namespace) -> int:
    from skoop.eval.report import report

    path = report([Path(r) for r in args.runs], Path(args.out), paper=args.paper)
    print(f"wrote {path} (and its plots)")
    return 0


def cmd_play(args: argparse.Namespace) -> int:
    from skoop.eval.play import RenderingUnavailable, play

    try:
        path = play(
            Path(args.run_dir),
            side=args.side,
            video=Path(args.video) if args.video else None,
            seconds=args.seconds,
            width=args.width,
            height=args.height,
            seed=args.seed,
            gif_fps=args.gif_fps,
            overrides=args.overrides,
        )
    except RenderingUnavailable as e:
        print(f"skoop play: {e}", file=sys.stderr)
        return 2
    print(f"wrote {path}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="skoop", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    p = sub.add_parser("info", help="versions and a native-core check")
    p.set_defaults(func=cmd_info)

    p = sub.add_parser("bench", help="benchmarks against baselines measured in the same run")
    p.add_argument(
        "suite",
        choices=["native", "nn", "env", "train", "ranks"],
        help="native: the Rust core vs numpy; nn: equivariant vs plain MLPs; env: env steps vs raw physics;"
        " train: seconds per iteration of ppo, ppo-eqic, skoop; ranks: 2 training ranks vs 1 (one core each)",
    )
    p.add_argument("--quick", action="store_true", help="small sizes (seconds instead of a minute)")
    p.add_argument(
        "--threads",
        type=_at_least(0),
        default=0,
        help="threads (native, env: default all cores; nn: torch threads, default 1)",
    )
    p.add_argument("--seed", type=_at_least(0), default=0)
    p.add_argument(
        "--num-envs",
        type=_at_least(1),
        dest="num_envs",
        help="native, env, train, ranks: the number of envs (train default 256; ranks: per rank, default 128)",
    )
    p.add_argument("--robot", help="env: the robot (default cyberdog2; go2)")
    p.add_argument(
        "--iterations", type=_at_least(1), help="train: timed rounds (default 6); ranks: per run (default 10)"
    )
    p.add_argument("--device", help="train: the policy's and learner's device, cpu or cuda (default cpu)")
    p.add_argument(
        "--config", metavar="YAML", help="train: a preset applied to every variant, e.g. configs/cpu/stand-dance.yaml"
    )
    p.add_argument("--json", metavar="PATH", help="also write the results as JSON")
    p.set_defaults(func=cmd_bench)

    p = sub.add_parser(
        "train",
        help="train a variant on a task (small CPU defaults; configs/ for paper scale)",
        epilog="On several processes, GPUs or machines: torchrun --nproc_per_node N -m skoop train ... "
        "(--num-envs is the total over the ranks; README 'Training on several processes').",
    )
    p.add_argument("--task", help="stand-dance (default), walk-slope, push-door, walk-flat (4 legs, not the paper's)")
    p.add_argument("--algo", help="ppo, ppo-eqic, skoop-nosym-nopred, skoop-nosym, skoop-nopred, skoop (default)")
    p.add_argument("--robot", help="cyberdog2 (default) or go2")
    p.add_argument("--num-envs", type=_at_least(1), dest="num_envs", help="default 64")
    p.add_argument("--iterations", type=_at_least(1), help="total learning iterations of the run (also when resuming)")
    p.add_argument("--seed", type=_at_least(0))
    p.add_argument("--device", help="cpu or cuda: the policy and learner; physics stays on CPU threads")
    p.add_argument("--run-dir", dest="run_dir", help="default: runs/<task>/<algo>/<time>")
    p.add_argument(
        "--resume",
        metavar="RUN_DIR",
        help="continue a run from its latest checkpoint (its config.yaml fixes task, algo, envs and seed)",
    )
    p.add_argument(
        "--config", metavar="YAML", help="a preset from configs/ (its settings apply before key=value overrides)"
    )
    p.add_argument(
        "overrides",
        nargs="*",
        metavar="key=value",
        help="any setting, e.g. ppo.learning_rate=3e-4 env.randomization.enabled=false",
    )
    p.set_defaults(func=cmd_train)

    p = sub.add_parser("export", help="the trained actor as ONNX (plain layers, mean action) plus its I/O description")
    p.add_argument("run_dir", metavar="RUN_DIR")
    p.add_argument("--out", help="output directory (default RUN_DIR/exported)")
    p.set_defaults(func=cmd_export)

    p = sub.add_parser(
        "eval", help="evaluate a run: success, TTC, CoT, SI (push-door); return, tracking, gait (others)"
    )
    p.add_argument("run_dir", metavar="RUN_DIR")
    p.add_argument(
        "--side",
        default="both",
        choices=["right", "left", "both"],
        help="the training task (right door / right turn), its mirror, or both (default; gives the SI)",
    )
    p.add_argument("--ood", action="store_true", help="initial roll, pitch and yaw each + U(+-15 deg)")
    p.add_argument(
        "--episodes", type=_at_least(1), default=64, help="episodes per side (rounded up to a multiple of the envs)"
    )
    p.add_argument("--num-envs", type=_at_least(1), default=32, dest="num_envs")
    p.add_argument("--seed", type=_at_least(0), default=0)
    p.add_argument(
        "--gait-window",
        type=_pair,
        dest="gait_window",
        metavar="START,END",
        help="stand-dance steady-state window in steps (default: the reference's)",
    )
    p.add_argument("--json", action="store_true", help="print the full result as JSON")
    p.add_argument(
        "overrides", nargs="*", metavar="key=value", help="settings of the evaluation env, e.g. env.episode_length_s=40"
    )
    p.set_defaults(func=cmd_eval)

    p = sub.add_parser(
        "analyze", help="the Koopman model: spectrum, controllability, prediction errors, invariant-mode ablation"
    )
    p.add_argument("run_dir", metavar="RUN_DIR")
    p.add_argument("--episodes", type=_at_least(1), default=16, help="episodes recorded per side")
    p.add_argument("--num-envs", type=_at_least(1), default=16, dest="num_envs")
    p.add_argument("--seed", type=_at_least(0), default=0)
    p.add_argument("--rtol", type=float, help="relative rank tolerance of C (default: numpy's rule)")
    p.set_defaults(func=cmd_analyze)

    p = sub.add_parser("sim2sim", help="command-tracking robustness grid in the training and a different simulation")
    p.add_argument("run_dir", metavar="RUN_DIR")
    p.add_argument("--num-envs", type=_at_least(1), default=16, dest="num_envs")
    p.add_argument(
        "--seconds", type=_real(0, inclusive=False), default=40.0, help="episode length (the heading turns every 10 s)"
    )
    p.add_argument(
        "--simulations",
        type=_list(str),
        help="training,different,bullet (default: all three, bullet where the bullet extra is installed)",
    )
    p.add_argument("--conditions", type=_list(str), help="a subset of the grid, e.g. 'nominal,friction 0.4'")
    p.add_argument("--seed", type=_at_least(0), default=0)
    p.set_defaults(func=cmd_sim2sim)

    p = sub.add_parser("sweep", help="train variants x seeds as parallel processes (resumable)")
    p.add_argument("--task", required=True)
    p.add_argument("--algos", type=_list(str), required=True, help="comma-separated variants, e.g. ppo,ppo-eqic,skoop")
    p.add_argument("--seeds", type=_list(int), required=True, help="comma-separated seeds, e.g. 0,1,2")
    p.add_argument("--iterations", type=_at_least(1), default=100, help="total iterations of each run")
    p.add_argument("--num-envs", type=_at_least(1), dest="num_envs")
    p.add_argument(
        "--jobs", type=_at_least(0), default=0, help="parallel runs (default: one per core; on a cluster, all)"
    )
    p.add_argument("--out", help="sweep directory (default runs/sweep/<task>)")
    p.add_argument(
        "--config", metavar="YAML", help="a preset for every run, e.g. configs/cpu/stand-dance.yaml (as train's)"
    )
    p.add_argument(
        "--launcher",
        choices=["local", "slurm", "submitit-local"],
        default="local",
        help="local processes (default), one Slurm job a run through submitit, or submitit's local executor",
    )
    p.add_argument(
        "--launcher-param",
        dest="launcher_params",
        action="append",
        default=[],
        metavar="key=value",
        help="submitit executor parameter, e.g. timeout_min=600 slurm_partition=gpu gpus_per_node=1 (repeatable)",
    )
    p.add_argument("overrides", nargs="*", metavar="key=value", help="settings for every run")
    p.set_defaults(func=cmd_sweep)

    p = sub.add_parser("report", help="Markdown tables (mean +- std over seeds) and PNG plots from runs")
    p.add_argument("runs", nargs="+", metavar="RUNS", help="run directories or directories above them")
    p.add_argument("--out", required=True, help="output directory")
    p.add_argument("--paper", action="store_true", help="set the paper's published numbers beside ours")
    p.set_defaults(func=cmd_report)

    p = sub.add_parser("play", help="render a rollout of the policy to MP4 or GIF (offscreen OpenGL)")
    p.add_argument("run_dir", metavar="RUN_DIR")
    p.add_argument(
        "--side", default="right", choices=["right", "left", "both"], help="both: the task and its mirror side by side"
    )
    p.add_argument("--video", help="output .mp4 or .gif (default RUN_DIR/eval/play_<side>.mp4)")
    p.add_argument("--seconds", type=_real(0, inclusive=False), default=10.0)
    p.add_argument("--width", type=_at_least(16), default=640)
    p.add_argument("--height", type=_at_least(16), default=480)
    p.add_argument("--seed", type=_at_least(0), default=0)
    p.add_argument(
        "--gif-fps", type=_real(0, inclusive=False), default=25.0, help="a GIF's frames per second (default 25)"
    )
    p.add_argument(
        "overrides", nargs="*", metavar="key=value", help="settings of the env, e.g. env.commands.fixed=0.5,0,0"
    )
    p.set_defaults(func=cmd_play)

    p = sub.add_parser("check-symmetry", help="check a task's declared mirror symmetry on the real simulation")
    p.add_argument("--task", required=True, help="task name, e.g. stand-dance")
    p.add_argument("--robot", default="cyberdog2")
    p.add_argument("--pairs", type=_at_least(1), default=8, help="mirrored env pairs")
    p.add_argument("--steps", type=_at_least(1), default=10)
    p.add_argument("--tol", type=_real(0, inclusive=True), default=1e-5, help="largest error accepted")
    p.add_argument("--seed", type=_at_least(0), default=0)
    p.set_defaults(func=cmd_check_symmetry)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args, extra = parser.parse_known_args(argv)
    if extra:
        # key=value settings are accepted between options too (argparse takes a
        # positional list only in one piece): `eval RUN --episodes 1 env.x=2`
        if hasattr(args, "overrides") and all("=" in e and not e.startswith("-") for e in extra):
            args.overrides = [*args.overrides, *extra]
        else:
            parser.parse_args(argv)  # argparse's own message for what is left, exit 2
    try:
        return args.func(args)
    except (KeyError, ValueError, TypeError, OSError) as e:
        # bad input (an unknown task, a wrong setting): a clear message, not a traceback
        message = e.args[0] if isinstance(e, KeyError) and e.args else e
        print(f"skoop {args.command}: error: {message}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
