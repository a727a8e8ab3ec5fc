"""``skoop sweep``: the ablation (variants x seeds) as parallel training
processes within the machine's cores, one run directory each
(OUT/<algo>/seed<k>). Re-running the same command resumes unfinished runs
from their checkpoints and skips finished ones; a directory holding another
task's, variant's or seed's run is an error, and nothing is ever deleted.
Each run's output goes to its ``train.log``.

``launcher="slurm"`` hands each run to a Slurm cluster through submitit
instead (one job a run, the same commands; ``submitit-local`` is submitit's
executor on this machine, the same path without a cluster)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from skoop.rl.config import VARIANTS, apply_overrides, default_config, preset_overrides
from skoop.rl.train import checkpointed_iterations, load_config, terminate_as_interrupt

STOP_TIMEOUT_S = 120  # for a trainer to write its checkpoint after Ctrl-C
LAUNCHERS = ("local", "slurm", "submitit-local")


class TrainCommand:
    """A job's body on a cluster node (pickled by submitit): the `skoop train`
    command with its output appended to the run's train.log; returns its exit
    code. A stop that reaches this process (submitit's local executor sends
    SIGINT) is passed on as SIGTERM, on which the trainer checkpoints."""

    def __init__(self, cmd: list[str], log: Path):
        self.cmd, self.log = cmd, log

    def __call__(self) -> int:
        with open(self.log, "a") as log:
            proc = subprocess.Popen(
                self.cmd, stdout=log, stderr=subprocess.STDOUT, env=os.environ | {"PYTHONUNBUFFERED": "1"}
            )
        while True:
            try:
                return proc.wait()
            except KeyboardInterrupt:
                proc.send_signal(signal.SIGTERM)


class SubmittedRun:
    """A run handed to a scheduler through submitit, seen through the part of
    subprocess.Popen's interface the sweep uses."""

    def __init__(self, job: Any):
        self.job = job
        self.returncode: int | None = None

    def poll(self) -> int | None:
        if self.returncode is None and self.job.done():
            try:
                self.returncode = int(self.job.result())
            except Exception:  # the scheduler ended it (cancelled, killed, node lost): its submitit logs say why
                self.returncode = 1
        return self.returncode

    def send_signal(self, sig: int) -> None:
        # the scheduler's stop: Slurm's scancel sends SIGTERM to the job's
        # processes, on which the trainer checkpoints (within Slurm's KillWait)
        self.job.cancel(check=False)

    def wait(self, timeout: float | None = None) -> int:
        deadline = None if timeout is None else time.monotonic() + timeout
        while self.poll() is None:
            if deadline is not None and time.monotonic() > deadline:
                raise subprocess.TimeoutExpired(str(self.job.job_id), timeout or 0.0)
            time.sleep(0.5)
        assert self.returncode is not None  # poll() set it
        return self.returncode

    def kill(self) -> None:
        self.job.cancel(check=False)


def submitit_executor(launcher: str, folder: Path, parameters: Mapping[str, Any]):
    """submitit's executor for `launcher` (slurm or submitit-local), its job
    files in `folder`; `parameters` go to update_parameters (timeout_min,
    slurm_partition, gpus_per_node, ...). One CPU a job unless they say
    otherwise, as the local pool runs one physics and one torch thread."""
    import submitit

    cluster = "local" if launcher == "submitit-local" else "slurm"
    executor = submitit.AutoExecutor(folder=folder, cluster=cluster)
    defaults: dict[str, Any] = {"cpus_per_task": 1, "timeout_min": 24 * 60}
    try:
        executor.update_parameters(**(defaults | dict(parameters)))
    except (NameError, TypeError, ValueError) as e:  # submitit names an unknown parameter with a NameError
        raise ValueError(f"--launcher-param: {e}") from None
    return executor


@dataclass
class Job:
    algo: str
    seed: int
    run_dir: Path
    process: subprocess.Popen | SubmittedRun | None = None
    returncode: int | None = None
    start_iterations: int = 0  # checkpointed when it was started

    @property
    def started(self) -> subprocess.Popen | SubmittedRun:
        """Its process, once started."""
        if self.process is None:
            raise RuntimeError(f"{self.algo} seed {self.seed} has not been started")
        return self.process


def _check_existing(job: Job, task: str) -> None:
    """An existing run directory must hold this job's run."""
    if not (job.run_dir / "config.yaml").is_file():
        return
    cfg = load_config(job.run_dir)
    if (cfg.task, cfg.algo, cfg.seed) != (task, job.algo, job.seed):
        raise ValueError(
            f"{job.run_dir} holds a run of {cfg.task}/{cfg.algo}/seed {cfg.seed}, "
            f"not {task}/{job.algo}/seed {job.seed}: use another --out"
        )


def command(
    task: str, job: Job, iterations: int, num_envs: int | None, overrides: list[str], config: Path | None = None
) -> list[str]:
    """The `skoop train` call of a job: a resume where it had a checkpoint when
    started. A `config` preset applies before the sweep's own settings, as
    `skoop train --config` applies it before its flags and overrides."""
    base = [sys.executable, "-m", "skoop.cli", "train", "--iterations", str(iterations)]
    if job.start_iterations > 0:
        return base + ["--resume", str(job.run_dir)]
    # a start that never checkpointed starts again in the same directory
    cmd = base + ["--task", task, "--algo", job.algo, "--seed", str(job.seed), "--run-dir", str(job.run_dir)]
    if num_envs is not None:
        cmd += ["--num-envs", str(num_envs)]
    if config is not None:
        cmd += ["--config", str(config)]
    # one physics thread and one torch thread per process: the processes are the
    # parallelism; the Koopman update runs in turn with PPO's (the same result)
    return cmd + ["env.sim_threads=1", "torch_threads=1", "koopman.background_update=false", *overrides]


@terminate_as_interrupt()  # a `kill` of the sweep stops and checkpoints its runs too
def sweep(
    task: str,
    algos: list[str],
    seeds: list[int],
    out: Path,
    iterations: int,
    num_envs: int | None = None,
    jobs: int = 0,
    overrides: Sequence[str] = (),
    poll_s: float = 0.5,
    launcher: str = "local",
    launcher_params: Mapping[str, Any] | None = None,
    config: Path | None = None,
) -> int:
    """Run every (algo, seed) to `iterations`; returns 0 if all finished.
    `jobs` bounds the runs at a time (default: one a core here; all of them on
    a cluster, whose scheduler queues them). `config` is a preset file (e.g.
    configs/cpu/stand-dance.yaml) for every run."""
    if launcher not in LAUNCHERS:
        raise ValueError(f"unknown launcher {launcher!r}; known: {', '.join(LAUNCHERS)}")
    unknown = [a for a in algos if a not in VARIANTS]
    if unknown:
        raise ValueError(f"unknown variants {unknown}; known: {list(VARIANTS)}")
    if not algos or not seeds:
        raise ValueError("a sweep needs at least one variant and one seed")
    if iterations < 1:
        raise ValueError(f"--iterations must be at least 1, got {iterations}")
    if any(s < 0 for s in seeds):
        raise ValueError(f"--seeds must be integers >= 0, got {seeds}")
    # every run's settings, checked here: a bad task or override would otherwise
    # only fail inside each child process, whose messages go to its own log
    preset = preset_overrides(config) if config is not None else []
    for algo in algos:
        apply_overrides(default_config(task, algo), preset + list(overrides))
    executor = None
    if launcher != "local":
        executor = submitit_executor(launcher, out / "submitit", launcher_params or {})
    todo: list[Job] = []
    for algo in dict.fromkeys(algos):  # each (algo, seed) once, in the order given
        for seed in dict.fromkeys(seeds):
            job = Job(algo, seed, out / algo / f"seed{seed}")
            _check_existing(job, task)
            if checkpointed_iterations(job.run_dir) >= iterations:
                print(f"[sweep] {algo} seed {seed}: finished already ({job.run_dir})", flush=True)
            else:
                todo.append(job)
    running: list[Job] = []
    finished: list[Job] = []
    total = len(todo)
    # here one a core; a cluster's scheduler queues them all
    parallel = jobs if jobs > 0 else max(1, total) if executor is not None else max(1, os.cpu_count() or 1)
    print(f"[sweep] {task}: {total} run(s) to do, {parallel} at a time ({launcher}), in {out}", flush=True)
    start = time.monotonic()
    try:
        while todo or running:
            while todo and len(running) < parallel:
                job = todo.pop(0)
                job.start_iterations = checkpointed_iterations(job.run_dir)
                cmd = command(task, job, iterations, num_envs, list(overrides), config)
                job.run_dir.mkdir(parents=True, exist_ok=True)
                if executor is not None:
                    job.process = SubmittedRun(executor.submit(TrainCommand(cmd, job.run_dir / "train.log")))
                else:
                    log = open(job.run_dir / "train.log", "a")  # noqa: SIM115 (closed with the process)
                    # a session of its own: Ctrl-C reaches the sweep only, which forwards one stop signal
                    job.process = subprocess.Popen(
                        cmd,
                        stdout=log,
                        stderr=subprocess.STDOUT,
                        env=os.environ | {"PYTHONUNBUFFERED": "1"},
                        start_new_session=True,
                    )
                    log.close()
                running.append(job)
                verb = "resuming" if "--resume" in cmd else "starting"
                print(f"[sweep] {verb} {job.algo} seed {job.seed} (log: {job.run_dir / 'train.log'})", flush=True)
            for job in list(running):
                if job.started.poll() is not None:
                    job.returncode = job.started.returncode
                    running.remove(job)
                    finished.append(job)
                    state = (
                        "done"
                        if job.returncode == 0
                        else f"FAILED (exit {job.returncode}; see {job.run_dir / 'train.log'})"
                    )
                    print(
                        f"[sweep] {len(finished)}/{total} {job.algo} seed {job.seed}: "
                        f"{state} after {time.monotonic() - start:.0f} s",
                        flush=True,
                    )
            time.sleep(poll_s)
    except KeyboardInterrupt:
        # the trainers checkpoint on SIGTERM as on Ctrl-C (SIGINT may be ignored
        # in background jobs); the same command resumes them
        for job in running:
            job.started.send_signal(signal.SIGTERM)
        saved = 0
        for job in running:
            try:
                job.started.wait(timeout=STOP_TIMEOUT_S)
            except subprocess.TimeoutExpired:
                job.started.kill()
                print(
                    f"[sweep] {job.algo} seed {job.seed} did not stop within {STOP_TIMEOUT_S} s: killed",
                    file=sys.stderr,
                )
            saved += checkpointed_iterations(job.run_dir) > job.start_iterations  # progress made it to disk
        print(
            f"\n[sweep] interrupted: {saved}/{len(running)} running run(s) checkpointed new progress; "
            "run the same command to resume",
            file=sys.stderr,
        )
        return 130
    failed = [j for j in finished if j.returncode != 0]
    print(
        f"[sweep] {len(finished) - len(failed)}/{total} run(s) finished"
        + (f", {len(failed)} failed" if failed else ""),
        flush=True,
    )
    return 1 if failed else 0
