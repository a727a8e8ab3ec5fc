import os

import torch

from skoop.rl.runner import _clock, atomic_save


def test_the_eta_counts_hours_past_a_day():
    assert _clock(0) == "0:00:00"
    assert _clock(59.6) == "0:01:00"
    assert _clock(41.7 * 3600) == "41:42:00"


def test_an_atomic_save_leaves_one_file_with_the_umask_permissions(tmp_path):
    old = os.umask(0o027)
    try:
        atomic_save({"iter": 3}, tmp_path / "model_3.pt")
    finally:
        os.umask(old)
    assert [p.name for p in tmp_path.iterdir()] == ["model_3.pt"]
    assert (tmp_path / "model_3.pt").stat().st_mode & 0o777 == 0o640
    assert torch.load(tmp_path / "model_3.pt") == {"iter": 3}
