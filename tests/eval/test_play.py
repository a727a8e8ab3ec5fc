"""`skoop play`: a real offscreen rendering to MP4 and GIF, and a clear error
without an OpenGL backend. Run as processes: MuJoCo picks its OpenGL backend
when it is imported."""

import os
import subprocess
import sys

import imageio.v2 as imageio
import numpy as np


def play(*args, env=None):
    return subprocess.run(
        [sys.executable, "-m", "skoop.cli", "play", *map(str, args)],
        capture_output=True,
        text=True,
        timeout=600,
        env=env,
    )


def test_renders_the_doors_to_mp4_and_gif(runs, tmp_path):
    run = runs["push-door"]
    mp4, gif = tmp_path / "door.mp4", tmp_path / "door.gif"
    res = play(run, "--side", "left", "--seconds", "0.3", "--width", "160", "--height", "120", "--video", mp4)
    assert res.returncode == 0, res.stderr
    with imageio.get_reader(mp4) as reader:
        assert reader.count_frames() == 15  # 0.3 s at the policy's 50 Hz
        first = reader.get_data(0)
    assert first.shape == (120, 160, 3)
    assert np.std(first) > 5  # an image, not a blank frame
    res = play(run, "--side", "both", "--seconds", "0.2", "--width", "64", "--height", "48", "--video", gif)
    assert res.returncode == 0, res.stderr
    with imageio.get_reader(gif) as reader:
        both = reader.get_data(0)
    assert both.shape[:2] == (48, 128)  # right and left side by side
    # the right half is the right door's first frame, rendered alone
    right = tmp_path / "right.gif"
    assert play(run, "--seconds", "0.2", "--width", "64", "--height", "48", "--video", right).returncode == 0
    with imageio.get_reader(right) as reader:
        alone = reader.get_data(0)
    assert (
        np.abs(both[:, :64, :3].astype(int) - alone[:, :, :3].astype(int)).mean() < 2
    )  # GIF palettes may differ a little


def test_a_gif_keeps_the_frames_its_rate_asks_for(runs, tmp_path):
    run, counts = runs["push-door"], {}
    for fps in ("25", "12.5"):
        gif = tmp_path / f"door{fps}.gif"
        args = ("--seconds", "0.4", "--width", "32", "--height", "24", "--gif-fps", fps, "--video", gif)
        assert play(run, *args).returncode == 0
        with imageio.get_reader(gif) as reader:
            counts[fps] = reader.get_length()
    assert counts == {"25": 10, "12.5": 5}  # 20 policy steps at 50 Hz: every 2nd, every 4th


def test_settings_reach_the_rendered_env(runs, tmp_path):
    run, gif = runs["walk-slope"], tmp_path / "walk.gif"
    args = ("--seconds", "0.1", "--width", "32", "--height", "24", "--video", gif)
    assert play(run, *args, "env.commands.fixed=0.3,0,0").returncode == 0
    res = play(run, *args, "env.no_such_setting=1")
    assert res.returncode != 0 and "no_such_setting" in res.stderr


def test_no_gl_backend_is_a_clear_error(runs, tmp_path):
    res = play(
        runs["push-door"],
        "--seconds",
        "0.1",
        "--video",
        tmp_path / "x.mp4",
        env=os.environ | {"MUJOCO_GL": "nonexistent"},
    )
    assert res.returncode == 2
    assert "no OpenGL backend" in res.stderr and "apt-get install" in res.stderr


def test_bad_video_name(runs, tmp_path):
    res = play(runs["push-door"], "--seconds", "0.1", "--width", "32", "--height", "32", "--video", tmp_path / "x.avi")
    assert res.returncode == 2 and ".mp4 or .gif" in res.stderr
