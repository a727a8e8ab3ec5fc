"""scripts/shrink-gif: a play GIF with fewer frames, cropped, on one small palette."""

import subprocess
import sys
from pathlib import Path

import imageio.v3 as iio
import numpy as np
from PIL import Image

SCRIPT = Path(__file__).resolve().parents[2] / "scripts" / "shrink-gif"


def shrink(*args):
    return subprocess.run([sys.executable, str(SCRIPT), *map(str, args)], capture_output=True, text=True)


def test_frames_crop_palette_and_duration(tmp_path):
    frames = np.zeros((10, 30, 40, 3), dtype=np.uint8)
    for i, f in enumerate(frames):  # a square moving over a two-colour floor
        f[:, :, 2] = 90
        f[10:20, 2 + 3 * i : 12 + 3 * i] = (250, 200, 40)
    src, dst = tmp_path / "in.gif", tmp_path / "out.gif"
    iio.imwrite(src, frames, duration=40, loop=0)
    done = shrink(src, dst, "--every", "2", "--crop", "1,2,3,4", "--colors", "8")
    assert done.returncode == 0, done.stderr
    out = iio.imread(dst, index=None)
    assert out.shape[:3] == (5, 27, 33)
    assert iio.immeta(dst)["duration"] == 80  # every second frame, shown twice as long
    with Image.open(dst) as im:
        assert len(im.getpalette()) // 3 <= 8
    # frame 2 of the output is frame 4 of the input, cropped (colours mapped to the palette)
    square = out[2][10 - 1 : 20 - 1, 2 + 12 - 3 : 12 + 12 - 3]
    assert np.abs(square.astype(int) - (250, 200, 40)).max() <= 16


def test_bad_arguments_are_named(tmp_path):
    src = tmp_path / "in.gif"
    iio.imwrite(src, np.zeros((2, 8, 8, 3), dtype=np.uint8), duration=40)
    for args in (["--every", "0"], ["--colors", "1"], ["--crop", "1,2"], ["--crop", "4,4,0,0"]):
        done = shrink(src, tmp_path / "out.gif", *args)
        assert done.returncode != 0 and "shrink-gif:" in done.stderr, args
