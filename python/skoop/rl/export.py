"""``skoop export RUN_DIR``: the trained actor as an ONNX graph (deterministic
mean action, any observation normaliser baked in, no symmetry code: an
equivariant actor is exported as the plain layers it computes) plus a JSON
that says how to build its input and use its output."""

from __future__ import annotations

import contextlib
import copy
import dataclasses
import io
import json
import logging
from pathlib import Path

import numpy as np
import torch
from rsl_rl.models import MLPModel
from rsl_rl.utils import resolve_class

from skoop.envs import LeggedTask, make_task
from skoop.nn import export_plain
from skoop.rl.runner import checkpoint_fits, read_checkpoint, refuse_non_finite, rsl_rl_config
from skoop.rl.train import latest_checkpoint, load_config


def load_actor(run_dir: Path, checkpoint: Path | None = None) -> tuple[MLPModel, LeggedTask, dict]:
    """The run's actor with its trained weights, a one-env task for shapes, and the config."""
    cfg = load_config(run_dir)
    env_cfg = dataclasses.replace(cfg.env, num_envs=1)
    task = make_task(cfg.task, env_cfg, cfg.robot)
    rc = rsl_rl_config(cfg, task)
    obs = {k: torch.from_numpy(v) for k, v in task.last_obs.items()}
    from tensordict import TensorDict

    obs = TensorDict(obs, batch_size=[1])
    actor_class, actor_cfg = resolve_class(rc["actor"])
    with contextlib.redirect_stdout(io.StringIO()):
        actor = actor_class(obs, rc["obs_groups"], "actor", task.nj, **actor_cfg)
    path = checkpoint or latest_checkpoint(run_dir)
    state = read_checkpoint(path, "cpu")
    with checkpoint_fits(path):
        actor.load_state_dict(state["alg"]["actor_state_dict"])
    refuse_non_finite(actor, path)
    actor.eval()
    return (
        actor,
        task,
        {"cfg": cfg, "checkpoint": path.name, "iteration": state["iter"], "state": state, "rsl_rl_config": rc},
    )


def export(run_dir: Path, out_dir: Path | None = None) -> tuple[Path, Path]:
    actor, task, info = load_actor(run_dir)
    out_dir = out_dir or run_dir / "exported"
    out_dir.mkdir(parents=True, exist_ok=True)
    plain = copy.deepcopy(actor)
    plain.mlp = export_plain(plain.mlp)  # nn.Sequential of nn.Linear / activations
    module = plain.as_onnx()
    module.eval()
    onnx_path = out_dir / "policy.onnx"
    inputs = module.get_dummy_inputs()
    # the exporter prints its progress and logs a warning for every torchvision op it cannot register
    registration = logging.getLogger("torch.onnx._internal.exporter._registration")
    level, registration.level = registration.level, logging.ERROR
    try:
        with contextlib.redirect_stdout(io.StringIO()):
            torch.onnx.export(
                module,
                inputs,
                str(onnx_path),
                input_names=module.input_names,
                output_names=module.output_names,
                dynamic_shapes=tuple({0: torch.export.Dim("batch")} for _ in inputs),
                opset_version=18,
                external_data=False,  # one self-contained file to deploy, weights inside
            )
    finally:
        registration.setLevel(level)
    cfg = info["cfg"]
    robot = task.robot
    layout = [
        {
            "name": f.name,
            "kind": type(f.kind).__name__,
            "dim": f.kind.dim,
            "scale": list(np.broadcast_to(f.scale, (f.kind.dim,)).tolist()),
            "offset": off,
        }
        for f, off in zip(task.policy_layout.fields, task.policy_layout.offsets, strict=False)
    ]
    spec = {
        "task": cfg.task,
        "algo": cfg.algo,
        "robot": robot.name,
        "checkpoint": info["checkpoint"],
        "iteration": info["iteration"],
        "input": {
            "name": module.input_names[0],
            "dim": task.policy_layout.dim,
            "history_frames": cfg.env.history,
            "newest_frame": "last",
            "fields": layout,
        },
        "output": {
            "name": module.output_names[0],
            "joint_names": list(robot.joint_names),
            "target": "joint position target = default_joint_pos + action_scale * action",
            "default_joint_pos": task.default_q.tolist(),
            "action_scale": robot.action_scale,
            "kp": robot.kp,
            "kd": robot.kd,
            "torque_limits": robot.joint_torque_limits.tolist(),  # N m, per joint
        },
        "control_dt": task.dt,
    }
    json_path = out_dir / "policy.json"
    json_path.write_text(json.dumps(spec, indent=2))
    return onnx_path, json_path
