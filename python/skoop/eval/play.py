"""``skoop play RUN_DIR``: roll out a trained policy in one env and render it
with MuJoCo's offscreen renderer to an MP4 or GIF.

Offscreen OpenGL needs a backend: EGL (a GPU machine, or Mesa's software EGL),
or OSMesa (software, Debian's libosmesa6). With MUJOCO_GL unset, the first
backend that renders in a probe process is used; MuJoCo reads MUJOCO_GL when
it is imported, so this module imports MuJoCo only after choosing.
"""

from __future__ import annotations

import math
import os
import subprocess
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any, cast

BACKENDS = ("egl", "osmesa")
VIDEO_SUFFIXES = (".mp4", ".gif")
_PROBE = "import mujoco\nwith mujoco.Renderer(mujoco.MjModel.from_xml_string('<mujoco/>'), 8, 8) as r: r.render()"


class RenderingUnavailable(RuntimeError):
    pass


def _renders(backend: str) -> tuple[bool, str]:
    try:
        res = subprocess.run(
            [sys.executable, "-c", _PROBE],
            env=os.environ | {"MUJOCO_GL": backend},
            capture_output=True,
            text=True,
            timeout=120,
        )
    except subprocess.TimeoutExpired:
        return False, "timed out"
    last = (res.stderr.strip().splitlines() or [""])[-1]
    return res.returncode == 0, last


def choose_gl_backend() -> str:
    """The offscreen backend to use (MUJOCO_GL if set and working), set in the environment."""
    tried = []
    wanted = os.environ.get("MUJOCO_GL")
    for backend in [wanted] if wanted else BACKENDS:
        ok, why = _renders(backend)
        if ok:
            os.environ["MUJOCO_GL"] = backend
            return backend
        tried.append(f"{backend}: {why}")
    raise RenderingUnavailable(
        "no OpenGL backend for offscreen rendering ("
        + "; ".join(tried)
        + "). Install a software one, e.g. on Debian/Ubuntu"
        " `apt-get install libegl1 libgl1-mesa-dri` (then MUJOCO_GL=egl)"
        " or `apt-get install libosmesa6` (MUJOCO_GL=osmesa)"
    )


GIF_FPS = 25.0  # GIFs play at most ~50 fps; 25 keeps them small


def write_video(frames: list, path: Path, fps: float, gif_fps: float = GIF_FPS) -> Path:
    """MP4 (H.264 through imageio's ffmpeg) or GIF (Pillow), by the file's
    suffix; a GIF keeps every k-th frame, k the nearest to fps / gif_fps."""
    path.parent.mkdir(parents=True, exist_ok=True)
    suffix = path.suffix.lower()
    if suffix == ".gif":
        from PIL import Image

        step = max(1, int(round(fps / gif_fps)))
        images = [Image.fromarray(f) for f in frames[::step]]
        images[0].save(path, save_all=True, append_images=images[1:], duration=int(round(1000 * step / fps)), loop=0)
    elif suffix == ".mp4":
        import imageio.v2 as imageio

        with imageio.get_writer(path, fps=fps, codec="libx264", quality=7, macro_block_size=8) as writer:
            for f in frames:
                # imageio before 2.39 annotates the v2 writer as its base class, which lacks append_data
                cast(Any, writer).append_data(f)
    else:
        raise ValueError(f"--video must end in .mp4 or .gif, got {path.name}")
    return path


def play(
    run_dir: Path,
    side: str = "right",
    video: Path | None = None,
    seconds: float = 10.0,
    width: int = 640,
    height: int = 480,
    seed: int = 0,
    gif_fps: float = GIF_FPS,
    overrides: Sequence[str] = (),
) -> Path:
    """Render `seconds` of the policy; returns the video's path (default
    RUN_DIR/eval/play_<side>.mp4). ``side="both"`` puts the task and its mirror
    image side by side (the same seed, so the same draws mirrored where the
    task's draws are symmetric). A GIF has about `gif_fps` frames a second;
    `overrides` are settings of the env, after the task's evaluation commands
    (e.g. ``env.commands.fixed=0.5,0,0``), as for ``skoop eval``."""
    if side not in ("right", "left", "both"):
        raise ValueError(f"--side must be right, left or both, got {side!r}")
    if seconds <= 0 or width < 16 or height < 16:
        raise ValueError("--seconds must be positive and the frame at least 16 x 16 pixels")
    if not (math.isfinite(gif_fps) and gif_fps > 0):
        raise ValueError(f"--gif-fps must be a positive number, got {gif_fps}")
    if video is not None and Path(video).suffix.lower() not in VIDEO_SUFFIXES:
        raise ValueError(f"--video must end in .mp4 or .gif, got {Path(video).name}")
    backend = choose_gl_backend()
    import numpy as np

    from skoop.eval.run import load_run

    run = load_run(run_dir)
    video = Path(video or run.run_dir / "eval" / f"play_{side}.mp4")
    sides = ("right", "left") if side == "both" else (side,)
    clips = [_render(run, s, seconds, width, height, seed, overrides) for s in sides]
    frames = [np.concatenate(f, axis=1) for f in zip(*clips, strict=False)]
    print(
        f"[play] {run.label}, {' and '.join(sides)}: {len(frames)} frames rendered with MUJOCO_GL={backend}", flush=True
    )
    return write_video(frames, video, 1.0 / run.policy_dt, gif_fps)


def _render(run, side: str, seconds: float, width: int, height: int, seed: int, overrides: Sequence[str]) -> list:
    import mujoco
    import numpy as np

    from skoop.envs import make_task
    from skoop.eval.evaluate import command_overrides
    from skoop.eval.run import eval_env_config

    task = make_task(
        run.cfg.task,
        eval_env_config(
            run.cfg, 1, seed, mirrored=side == "left", overrides=[*command_overrides(run.cfg.task), *overrides]
        ),
        run.cfg.robot,
    )
    model = task.model
    model.vis.global_.offwidth, model.vis.global_.offheight = (
        max(width, model.vis.global_.offwidth),
        max(height, model.vis.global_.offheight),
    )
    data = mujoco.MjData(model)
    camera = mujoco.MjvCamera()
    camera.type = mujoco.mjtCamera.mjCAMERA_FREE
    # a three-quarter side view, mirrored for the mirrored task (the paper's right/left figure)
    camera.distance, camera.azimuth, camera.elevation = 2.6, 60.0 if side == "right" else -60.0, -15.0
    frames, obs = [], task.last_obs
    with mujoco.Renderer(model, height, width) as renderer:
        for _ in range(int(round(seconds / task.dt))):
            obs, *_ = task.step(run.policy(obs))
            data.qpos[:], data.qvel[:] = task.sim.qpos[0], task.sim.qvel[0]
            if task.sim.mocap_pos is not None and task.sim.mocap_quat is not None:
                data.mocap_pos[:], data.mocap_quat[:] = task.sim.mocap_pos[0], task.sim.mocap_quat[0]
            mujoco.mj_forward(model, data)
            camera.lookat[:] = np.array([data.qpos[0] + 0.3, data.qpos[1], 0.4])
            renderer.update_scene(data, camera=camera)
            frames.append(renderer.render().copy())
    return frames
