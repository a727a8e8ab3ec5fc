"""``skoop train``: a run directory, the resolved configuration, the runner,
and a checkpoint whatever way the run ends (finished, Ctrl-C, diverged).

A run directory holds ``config.yaml`` (the resolved TrainConfig),
``versions.json`` (packages, git state), checkpoints ``model_<it>.pt`` with
``latest.pt`` naming the newest, and TensorBoard logs. ``--resume RUN_DIR``
reads the configuration from there and trains on until ``iterations`` (the
total, not additional: re-running the same command after a crash finishes the
job).
"""

from __future__ import annotations

import contextlib
import io
import json
import platform
import signal
import subprocess
import sys
import threading
import time
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path

import torch
import yaml

from skoop import distributed
from skoop.distributed import StopRequest, World
from skoop.envs import RslRlVecEnv, make_task
from skoop.rl.config import TrainConfig, from_dict, read_settings, to_dict, validate
from skoop.rl.runner import SkoopRunner, atomic_write, remove_stale_temporaries, rsl_rl_config

EXIT_INTERRUPTED, EXIT_DIVERGED, EXIT_LOST_RANK = 130, 3, 4


def _versions() -> dict:
    out: dict[str, str | bool | None] = {"python": platform.python_version(), "platform": platform.platform()}
    for package in ("skoop", "torch", "mujoco", "rsl-rl-lib", "numpy"):
        try:
            out[package] = version(package)
        except PackageNotFoundError:
            out[package] = None
    root = source_checkout()
    if root is not None:
        try:
            commit = subprocess.run(
                ["git", "-C", str(root), "rev-parse", "HEAD"], capture_output=True, text=True, timeout=5
            )
            dirty = subprocess.run(
                ["git", "-C", str(root), "status", "--porcelain"], capture_output=True, text=True, timeout=5
            )
            if commit.returncode == 0:
                out["git_commit"], out["git_dirty"] = commit.stdout.strip(), bool(dirty.stdout.strip())
        except (OSError, subprocess.SubprocessError):
            pass
    return out


def source_checkout() -> Path | None:
    """The git work tree skoop runs from (an editable install), else None: an
    installed copy in site-packages may sit inside some other repository
    (a pyenv, a project's venv), whose commit is not skoop's."""
    root = Path(__file__).resolve().parents[3]
    if not (root / "python" / "skoop" / "__init__.py").is_file():
        return None
    try:
        top = subprocess.run(
            ["git", "-C", str(root), "rev-parse", "--show-toplevel"], capture_output=True, text=True, timeout=5
        )
    except (OSError, subprocess.SubprocessError):
        return None
    return root if top.returncode == 0 and Path(top.stdout.strip()).resolve() == root else None


def default_run_dir(cfg: TrainConfig) -> Path:
    return Path("runs") / cfg.task / cfg.algo / time.strftime("%Y%m%d-%H%M%S")


def build(cfg: TrainConfig, run_dir: Path, world: World | None = None) -> SkoopRunner:
    """The runner of `cfg`; in a distributed run, `cfg` is this rank's
    (skoop.distributed.rank_config) and the ranks have joined."""
    world = world or World()
    torch.set_num_threads(max(1, cfg.torch_threads))
    torch.manual_seed(cfg.seed)
    if cfg.device.startswith("cuda"):
        if not torch.cuda.is_available():
            raise ValueError(
                f"--device {cfg.device} was asked for, but torch sees no CUDA device "
                "(a CUDA run resumes on the CPU with --device cpu)"
            )
        index = torch.device(cfg.device).index
        if index is not None and index >= torch.cuda.device_count():
            raise ValueError(
                f"--device {cfg.device}: torch sees {torch.cuda.device_count()} CUDA device(s), numbered from 0"
            )
    validate(cfg)
    cfg.sync_env()
    task = make_task(cfg.task, cfg.env, cfg.robot)
    check_memory(cfg, task)
    env = RslRlVecEnv(task, device=cfg.device)
    with contextlib.redirect_stdout(io.StringIO()):  # rsl-rl-lib prints every model's structure
        runner = SkoopRunner(env, rsl_rl_config(cfg, task), str(run_dir), cfg.device, cfg.iterations, world)
    checkout = source_checkout()  # rsl-rl stores the git diff of these into the run's git/
    runner.logger.git_status_repos = [str(checkout)] if checkout is not None else []
    n_actor = sum(p.numel() for p in runner.alg.actor.parameters())
    n_critic = sum(p.numel() for p in runner.alg.critic.parameters())
    runner.say(
        f"[skoop] actor {type(runner.alg.actor.mlp).__name__} ({n_actor} parameters), "
        f"critic {type(runner.alg.critic.mlp).__name__} ({n_critic})"
    )
    return runner


def available_memory() -> int | None:
    """Bytes the kernel says can be allocated now (Linux's MemAvailable); None elsewhere."""
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    return None


def check_memory(cfg: TrainConfig, task) -> None:
    """The run's largest buffers against the memory available: a setting that
    passes validation but cannot fit (ppo.num_steps_per_env=100000000) is named
    here, rather than crashing an allocation later, even after the warm-up.
    Float32 counts per item, from what each buffer stores."""
    free = available_memory()
    if free is None:
        return
    obs = sum(v.shape[1] for v in task.last_obs.values())
    # rsl-rl's rollout storage per env-step: observations, actions, mean, std,
    # plus reward, done, value, return, advantage, log-prob
    needs = {"ppo.num_steps_per_env": cfg.num_envs * cfg.ppo.num_steps_per_env * (obs + 3 * task.nj + 6) * 4}
    if cfg.variant.koopman is not None:
        k, d = cfg.koopman, task.frame_layout.dim
        n = k.latent_multiplier * d
        # a minibatch's windows of states and latents, with their gradients
        needs["koopman.batch_size"] = 2 * k.batch_size * (k.horizon + 1) * (d + n) * 4
        # A (n x n) with its gradient and Adam's two moments
        needs["koopman.latent_multiplier"] = 4 * n * n * 4
        needs["koopman.replay_capacity"] = k.replay_capacity * (d + task.nj) * 4
    for name, need in needs.items():
        if need > free:
            value = cfg.ppo.num_steps_per_env if name.startswith("ppo.") else getattr(cfg.koopman, name.split(".")[1])
            raise ValueError(
                f"{name}={value} needs about {need / 2**30:.1f} GiB, more than the {free / 2**30:.1f} GiB available"
            )


def load_config(run_dir: Path) -> TrainConfig:
    path = run_dir / "config.yaml"
    if not path.is_file():
        raise FileNotFoundError(f"{run_dir} is not a skoop run directory (no config.yaml)")
    return from_dict(read_settings(path, "the run's config"))


def _read_latest(run_dir: Path, key: str, convert=lambda v: v):
    """`convert` of latest.pt's `key` ("file" or "iter"); None if latest.pt is
    missing, a ValueError naming it if it cannot be read."""
    pointer = run_dir / "latest.pt"
    if not pointer.is_file():
        return None
    try:
        return convert(torch.load(pointer, weights_only=False)[key])
    except Exception as e:
        raise ValueError(f"{pointer} is corrupt ({type(e).__name__}: {e})") from None


def latest_checkpoint(run_dir: Path) -> Path:
    name = _read_latest(run_dir, "file")
    if name is None:
        raise FileNotFoundError(f"no checkpoint in {run_dir} (latest.pt is missing)")
    # a file name in the run directory, as the runner writes it: a path elsewhere
    # (edited or foreign) would load a checkpoint of another run
    if not isinstance(name, str) or Path(name).name != name or name in ("", ".", ".."):
        raise ValueError(f"{run_dir / 'latest.pt'} names {name!r}, not a checkpoint file in the run directory")
    return run_dir / name


def checkpointed_iterations(run_dir: Path) -> int:
    """Iterations a run has completed and checkpointed (0 without latest.pt);
    a ValueError if latest.pt cannot be read."""
    done = _read_latest(run_dir, "iter", lambda it: int(it) + 1)
    return 0 if done is None else done


@contextlib.contextmanager
def terminate_as_interrupt():
    """SIGTERM (a scheduler's or `kill`'s stop) handled like Ctrl-C, so that it
    checkpoints too, also where SIGINT is ignored (a background job). Usable
    as a decorator."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def interrupt(signum, frame):
        # once: a second SIGTERM (a scheduler signals the whole process group,
        # the sweep forwards its own) must not cut the checkpoint short
        signal.signal(signal.SIGTERM, signal.SIG_IGN)
        raise KeyboardInterrupt

    previous = signal.signal(signal.SIGTERM, interrupt)
    try:
        yield
    finally:
        # None: the old handler was not set from Python; the default is the best guess
        signal.signal(signal.SIGTERM, signal.SIG_DFL if previous is None else previous)


@terminate_as_interrupt()
def train(cfg: TrainConfig, resume: Path | None = None) -> int:
    """Train (or resume) and return the process exit code. Started by torchrun,
    as one of its ranks (skoop.distributed)."""
    world = World.from_environment()
    if not world.distributed:
        return _train(cfg, resume, world)
    distributed.start(world, distributed.device_for(world, cfg.device))
    try:
        with StopRequest().installed() as stop:
            return _train(cfg, resume, world, stop)
    except RuntimeError as e:
        if not distributed.failed_collective(e):
            raise
        # before training began: a rank died or hangs (SKOOP_DIST_TIMEOUT_S)
        print(f"[skoop] rank {world.rank}: lost the other ranks ({_first_line(e)})", file=sys.stderr, flush=True)
        return EXIT_LOST_RANK
    finally:
        distributed.stop()


def _prepare_run_dir(cfg: TrainConfig, resume: Path | None) -> tuple[Path, Path | None, TrainConfig | None]:
    """Decide the run directory, write config.yaml (and versions.json for a new
    run); returns (run_dir, resume or None when there is nothing to resume,
    the configuration the run had before this resume)."""
    run_dir = resume or Path(cfg.run_dir or default_run_dir(cfg))
    if resume is not None and not (run_dir / "latest.pt").exists() and not any(run_dir.glob("model_*.pt")):
        # stopped before its first checkpoint (in the warm-up, say): nothing to lose
        print(f"[skoop] {run_dir} has no checkpoint yet: starting the run again from its config.yaml", flush=True)
        resume = None
    elif resume is None and (run_dir / "latest.pt").exists():
        raise ValueError(
            f"{run_dir} already holds a run with checkpoints: continue it with --resume {run_dir}, "
            "or choose another --run-dir"
        )
    validate(cfg)
    if run_dir.is_dir() and (stale := remove_stale_temporaries(run_dir)):
        print(
            f"[skoop] removed {len(stale)} unfinished write(s) of a process that died while saving: {', '.join(stale)}",
            flush=True,
        )
    previous = load_config(run_dir) if resume is not None else None
    cfg.run_dir = str(run_dir)
    cfg.sync_env()
    # the configuration that runs, also after a resume changed --iterations, --device or settings
    config_text = yaml.safe_dump(to_dict(cfg), sort_keys=False).encode()
    atomic_write(run_dir / "config.yaml", lambda f: _write(f, config_text))
    if resume is None:
        versions_text = json.dumps(_versions(), indent=2).encode()
        atomic_write(run_dir / "versions.json", lambda f: _write(f, versions_text))
    return run_dir, resume, previous


def _train(cfg: TrainConfig, resume: Path | None, world: World, stop: StopRequest | None = None) -> int:
    # rank 0 decides and writes; the same decision (or error), and its configuration, on every rank
    run_dir, resume, previous, cfg = distributed.main_result(lambda: (*_prepare_run_dir(cfg, resume), cfg))
    rank_cfg = distributed.rank_config(cfg, world)
    runner = build(rank_cfg, run_dir, world)
    if stop is not None:
        runner.stop_request = stop
    if resume is not None:
        ckpt = distributed.main_result(lambda: latest_checkpoint(run_dir))
        runner.load(str(ckpt))
        assert previous is not None  # read above for a resume
        runner.apply_learning_rates(cfg, restart_adaptive=previous.ppo.learning_rate != cfg.ppo.learning_rate)
        runner.say(
            f"[skoop] resumed {run_dir} from {ckpt.name} (iteration {runner.current_learning_iteration + 1} done)"
        )
    done = 0 if runner.current_learning_iteration is None else runner.current_learning_iteration + 1
    remaining = cfg.iterations - done
    ranks = f" on {world.size} ranks ({rank_cfg.num_envs} each)" if world.distributed else ""
    runner.say(
        f"[skoop] {cfg.algo} on {cfg.task}: {cfg.num_envs} envs{ranks}, iterations {done}..{cfg.iterations}, "
        f"device {rank_cfg.device}, run {run_dir}"
    )
    if remaining <= 0:
        runner.say("[skoop] nothing to do: the run has reached its iterations")
        return 0
    try:
        if done == 0:
            runner.warm_up()
        runner.learn(remaining, init_at_random_ep_len=done == 0)
    except KeyboardInterrupt:
        it = runner.current_learning_iteration
        if not world.main:
            return EXIT_INTERRUPTED
        if it is not None:
            runner.save_interrupted(run_dir / f"model_{it}.pt")
            print(
                f"\n[skoop] interrupted: checkpoint of iteration {it + 1} in {run_dir}; "
                f"resume with skoop train --resume {run_dir}",
                file=sys.stderr,
            )
        else:
            print("\n[skoop] interrupted before the first iteration finished: nothing saved", file=sys.stderr)
        return EXIT_INTERRUPTED
    except RuntimeError as e:
        if not (world.distributed and distributed.failed_collective(e)):
            raise
        # another rank died or hangs; the learner here is every rank's, so rank 0 keeps it
        it, kept = runner.current_learning_iteration, ""
        if world.main and it is not None:
            runner.save_interrupted(run_dir / f"model_{it}.pt")
            kept = f"; checkpoint of iteration {it + 1} in {run_dir}"
        print(f"[skoop] rank {world.rank}: lost the other ranks ({_first_line(e)}){kept}", file=sys.stderr, flush=True)
        return EXIT_LOST_RANK
    except FloatingPointError as e:  # SkoopPPO's non-finite update, or the simulation's (SimulationDiverged)
        path = run_dir / "last_good.pt"
        saved = runner.save_last_good(path)
        where = f"the last good state is in {path}" if saved else "no iteration finished, nothing saved"
        print(f"[skoop] stopped: {e}; {where}", file=sys.stderr)
        return EXIT_DIVERGED
    runner.say(f"[skoop] done: {run_dir}")
    return 0


def _first_line(e: BaseException) -> str:
    text = str(e).strip()
    return text.splitlines()[0] if text else type(e).__name__


def _write(f, data: bytes) -> None:
    f.write(data)
