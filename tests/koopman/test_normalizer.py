import numpy as np
import pytest
import torch

from skoop.koopman import RunningNormalizer
from skoop.symmetry import C2, Rep, SymmetryError

REP = Rep.signed_perm(C2, {"sagittal": ([1, 0, 2, 3], [1, 1, -1, 1])})


def test_running_statistics_match_numpy_over_all_batches():
    rng = np.random.default_rng(0)
    norm = RunningNormalizer(4)
    data = [rng.normal(3.0, 2.0, (n, 4)) for n in (1, 7, 100, 3)]
    for d in data:
        norm.update(d)
    allx = np.concatenate(data)
    mean, std = norm.statistics()
    np.testing.assert_allclose(mean.numpy(), allx.mean(0), rtol=1e-12)
    np.testing.assert_allclose(std.numpy(), np.sqrt(allx.var(0, ddof=1) + 1e-8), rtol=1e-12)
    np.testing.assert_allclose(norm(torch.as_tensor(allx)).numpy(), (allx - allx.mean(0)) / std.numpy(), rtol=1e-10)
    np.testing.assert_allclose(norm.denormalize(norm(torch.as_tensor(allx))).numpy(), allx, rtol=1e-10)


def test_identity_before_data():
    x = torch.randn(3, 4)
    torch.testing.assert_close(RunningNormalizer(4)(x), x)


def test_symmetric_statistics_make_normalisation_equivariant():
    rng = np.random.default_rng(1)
    norm = RunningNormalizer(4, REP)
    norm.update(rng.normal([1.0, -2.0, 5.0, 0.5], [1.0, 3.0, 2.0, 0.1], (500, 4)))  # very asymmetric data
    mean, std = norm.statistics()
    m = torch.as_tensor(REP.matrix(1))
    torch.testing.assert_close(m @ mean, mean)  # invariant mean (the sign-flipped coordinate's is 0)
    assert mean[2] == 0 and std[0] == std[1]
    x = torch.as_tensor(rng.standard_normal((10, 4)))
    torch.testing.assert_close(norm(x @ m.T), norm(x) @ m.T)


def test_symmetric_statistics_are_those_of_the_data_with_its_mirror_images():
    """A one-hot seen on one side only (the door's side flag) has mirrored mean
    0.5 and std 0.5, not the std 0 of each side's own samples."""
    rng = np.random.default_rng(2)
    data = rng.normal([1.0, 0.0, 0.3, 0.5], [0.0, 0.0, 2.0, 0.1], (300, 4))
    norm = RunningNormalizer(4, REP)
    for chunk in np.array_split(data, 7):
        norm.update(chunk)
    both = np.concatenate([data, data @ REP.matrix(1).T])
    mean, std = norm.statistics()
    np.testing.assert_allclose(mean.numpy(), both.mean(0), atol=1e-12)
    # the group-averaged sample variances, each with its own ddof=1
    np.testing.assert_allclose(std.numpy() ** 2, both.var(0) + 1e-8, rtol=2 / len(data))
    assert std[0] == pytest.approx(0.5, rel=1e-3) and std[1] == std[0]
    assert norm(torch.as_tensor(data)).abs().max() < 10


def test_a_coordinate_that_never_varies_is_only_centred():
    norm = RunningNormalizer(3)
    norm.update(np.array([[1.0, 0.0, 2.0], [1.0, 0.0, 4.0], [1.0, 0.0, 3.0]]))
    mean, std = norm.statistics()
    np.testing.assert_allclose(std.numpy(), [1.0, 1.0, np.sqrt(1.0 + 1e-8)])
    # the flag's unseen value 0 and the constant's unseen value 1 stay one unit off
    torch.testing.assert_close(
        norm(torch.tensor([[0.0, 1.0, 3.0]], dtype=torch.float64)),
        torch.tensor([[-1.0, 1.0, 0.0]], dtype=torch.float64),
    )


def test_staged_batches_join_the_statistics_at_commit():
    rng = np.random.default_rng(4)
    norm = RunningNormalizer(4, REP)
    first = rng.normal(1.0, 2.0, (50, 4))
    norm.update(first)
    before = norm.statistics()
    staged = [rng.normal(-3.0, 0.5, (n, 4)) for n in (1, 9, 30)]
    for batch in staged:
        norm.stage(batch)
    for now, then in zip(norm.statistics(), before, strict=True):
        torch.testing.assert_close(now, then)
    assert norm.staged_count == 40
    # staged data survives a checkpoint
    copy = RunningNormalizer(4, REP)
    copy.load_state_dict(norm.state_dict())
    assert copy.staged_count == 40
    for n in (norm, copy):
        n.commit()
    every = RunningNormalizer(4, REP)
    every.update(np.concatenate([first, *staged]))
    for n in (norm, copy):
        for got, want in zip(n.statistics(), every.statistics(), strict=True):
            torch.testing.assert_close(got, want, rtol=1e-12, atol=1e-12)
        assert n.staged_count == 0
    norm.commit()  # nothing staged: no change
    for got, want in zip(norm.statistics(), every.statistics(), strict=True):
        torch.testing.assert_close(got, want, rtol=1e-12, atol=1e-12)


def test_statistics_never_branch_on_the_buffers_values():
    """On a GPU such a branch waits for the device at every critic call; on
    the meta device (shapes without values) it raises."""
    norm = RunningNormalizer(4, REP)
    norm.update(np.random.default_rng(6).standard_normal((10, 4)))
    mean, std = norm.to("meta").statistics()
    assert mean.device.type == "meta" and std.shape == (4,)


def test_staging_takes_tensors_too():
    x = np.random.default_rng(7).standard_normal((20, 4))
    a, b = RunningNormalizer(4), RunningNormalizer(4)
    a.update(x)
    b.update(torch.as_tensor(x, dtype=torch.float32))
    for got, want in zip(b.statistics(), a.statistics(), strict=True):
        torch.testing.assert_close(got, want, rtol=1e-6, atol=1e-7)


def test_a_state_saved_before_staging_existed_loads():
    norm = RunningNormalizer(2)
    norm.update(np.array([[1.0, 2.0], [3.0, 5.0]]))
    old = {k: v for k, v in norm.state_dict().items() if k != "_extra_state"}
    loaded = RunningNormalizer(2)
    loaded.stage(
        np.array([[100.0, -100.0], [50.0, 20.0], [0.0, 3.0]])
    )  # staged before the load: replaced by nothing staged
    loaded.load_state_dict(old)
    torch.testing.assert_close(loaded.statistics(), norm.statistics())
    assert loaded.staged_count == 0
    loaded.update(np.array([[5.0, 7.0]]))
    norm.update(np.array([[5.0, 7.0]]))
    torch.testing.assert_close(loaded.statistics(), norm.statistics())


def test_bad_input_raises():
    with pytest.raises(ValueError, match="NaN"):
        RunningNormalizer(2).update(np.array([[np.nan, 0.0]]))
    with pytest.raises(SymmetryError):
        RunningNormalizer(3, REP)
