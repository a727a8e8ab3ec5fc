"""Online training of the Koopman autoencoders: real learning, small and fast."""

import numpy as np
import pytest
import torch

from skoop.koopman import KoopmanConfig, KoopmanTrainer, mirror_windows, prediction_errors, spectrum, windows

from .systems import A_TRUE, ACTION_REP, STATE_REP, Rollouts, lift, linear_step, symmetric_step


def uniform(lo, hi, dim):
    return lambda rng, n: rng.uniform(lo, hi, (n, dim))


def test_cdae_learns_a_lifted_linear_system_and_its_eigenvalues():
    torch.manual_seed(0)
    cfg = KoopmanConfig(
        kind="cdae", hidden_dims=(64, 64), replay_capacity=64 * 200, batch_size=256, beta_anneal_iterations=100
    )
    trainer = KoopmanTrainer(cfg, num_envs=64, state_dim=2, action_dim=1)
    sim = Rollouts(trainer, linear_step, lift, 64, 40, seed=0, init=uniform(-1, 1, 2), actions=uniform(-1, 1, 1))
    sim.step(200)  # warm-up fills the replay
    held_out = Rollouts(None, linear_step, lift, 1, 40, seed=1, init=uniform(-1, 1, 2), actions=uniform(-1, 1, 1))
    held_out.step(400)
    wx, wu = windows(*held_out.trajectory(), horizon=5)
    before = prediction_errors(trainer.model, trainer.normalizer, wx, wu).state_h_step
    for it in range(60):
        sim.step(2)
        trainer.update(it)
    after = prediction_errors(trainer.model, trainer.normalizer, wx, wu)
    x = trainer.normalizer(torch.as_tensor(wx, dtype=torch.float32))
    persistence = (x[:, -1] - x[:, 0]).square().mean().item()  # predicting "nothing moves"
    # measured when written: 0.027 after 50 iterations, against 2.2 for persistence
    assert after.state_h_step < 0.1 < persistence / 10
    assert after.state_h_step < before / 5
    learned = spectrum(trainer.model).eigenvalues
    for true in np.linalg.eigvals(A_TRUE):
        assert np.abs(learned - true).min() < 0.05, (true, learned)


def train_symmetric(kind):
    torch.manual_seed(0)
    cfg = KoopmanConfig(
        kind=kind,
        hidden_dims=(32, 32),
        replay_capacity=32 * 100,
        batch_size=128,
        minibatches_per_iteration=4,
        beta_anneal_iterations=100,
    )
    trainer = KoopmanTrainer(cfg, 32, 2, 1, STATE_REP, ACTION_REP, dtype=torch.float64)
    # states and actions drawn asymmetrically: nothing in the data is mirrored
    sim = Rollouts(
        trainer, symmetric_step, lambda s: s, 32, 30, seed=0, init=uniform(0, 1, 2), actions=uniform(-1, 0.5, 1)
    )
    sim.step(120)
    wx, wu = windows(*sim.trajectory(), horizon=5)
    mx, mu = mirror_windows(wx, wu, STATE_REP, ACTION_REP)
    gaps = []
    for it in range(40):
        if it % 10 == 0:
            e, m = (prediction_errors(trainer.model, trainer.normalizer, a, b) for a, b in [(wx, wu), (mx, mu)])
            gaps.append(
                max(
                    abs(e.reconstruction - m.reconstruction),
                    abs(e.latent_one_step - m.latent_one_step),
                    abs(e.state_h_step - m.state_h_step),
                )
                / e.state_h_step
            )
        sim.step()
        trainer.update(it)
    return gaps


def test_ecdae_errors_on_mirrored_trajectories_equal_the_originals_throughout_training():
    assert max(train_symmetric("ecdae")) < 1e-10  # measured: below 1e-15


def test_cdae_errors_on_mirrored_trajectories_differ():
    # the contrast that makes the test above meaningful (measured: 1.2 to 3.5 relative)
    assert max(train_symmetric("cdae")) > 1e-2


def labelled_trainer(num_envs=4, beta_anneal_iterations=100, **kw):
    cfg = KoopmanConfig(
        hidden_dims=(8,),
        replay_capacity=num_envs * 30,
        batch_size=16,
        horizon=3,
        beta_anneal_iterations=beta_anneal_iterations,
        **kw,
    )
    return KoopmanTrainer(cfg, num_envs, 3, 1)


def test_training_windows_come_from_single_episodes():
    trainer = labelled_trainer()
    rng = np.random.default_rng(0)
    episode, t = np.zeros(4), np.zeros(4)
    starts = np.ones(4, bool)
    for _ in range(50):
        trainer.add(np.stack([np.arange(4), episode, t], 1), t[:, None], starts)
        starts = rng.random(4) < 0.2
        episode, t = episode + starts, np.where(starts, 0, t + 1)
    batch = trainer.replay.sample(512, 0.4, 0)
    s = batch["states"]
    assert np.all(s[:, :, 1] == s[:, :1, 1]) and np.all(s[:, :, 0] == s[:, :1, 0])
    np.testing.assert_array_equal(np.diff(s[:, :, 2], axis=1), 1)


def test_critic_latent_is_the_models_prediction():
    trainer = labelled_trainer()
    added = [np.random.default_rng(k).normal(2.0, 3.0, (4, 3)) for k in range(10)]
    for k, s in enumerate(added):
        trainer.add(s, np.ones((4, 1)), np.full(4, k == 0))
    trainer.commit_statistics()
    every = np.concatenate(added).astype(np.float32)
    mean, std = torch.as_tensor(every.mean(0)), torch.as_tensor(every.std(0, ddof=1))
    x, u = torch.randn(6, 3), torch.randn(6, 1)
    z_now, z_next = trainer.latent(x), trainer.latent(x, u)
    m = trainer.model
    with torch.no_grad():
        z = m.encode((x - mean) / std)
        torch.testing.assert_close(z_now, z)
        torch.testing.assert_close(z_next, m.transition(z) + m.control(u))
    assert not z_next.requires_grad and z_next.shape == (6, trainer.latent_dim)


def test_added_states_join_the_statistics_when_committed_or_updated():
    trainer = labelled_trainer()
    rng = np.random.default_rng(5)
    states = [rng.normal(2.0, 3.0, (4, 3)) for _ in range(30)]
    for k, s in enumerate(states):
        trainer.add(s, np.ones((4, 1)), np.full(4, k == 0))
    assert trainer.normalizer.count == 0, "adds alone leave the statistics in use"
    trainer.update(0)
    mean, std = trainer.normalizer.statistics()
    every = np.concatenate(states).astype(np.float32).astype(np.float64)
    np.testing.assert_allclose(mean.numpy(), every.mean(0), rtol=1e-10)
    np.testing.assert_allclose(std.numpy(), np.sqrt(every.var(0, ddof=1) + 1e-8), rtol=1e-10)
    trainer.add(states[0] + 100.0, np.ones((4, 1)), np.zeros(4, bool))
    trainer.commit_statistics()
    assert trainer.normalizer.count == len(every) + 4


def test_state_round_trip_continues_identically(tmp_path):
    def run(trainer, start, steps):
        rng = np.random.default_rng(start)
        out = []
        for it in range(start, start + steps):
            trainer.add(rng.standard_normal((4, 3)), rng.standard_normal((4, 1)), rng.random(4) < 0.1)
            out.append(trainer.update(it)["koopman/loss"])
        return out

    a = labelled_trainer()
    rng = np.random.default_rng(9)
    for _ in range(30):
        a.add(rng.standard_normal((4, 3)), rng.standard_normal((4, 1)), rng.random(4) < 0.1)
    run(a, 0, 3)
    torch.save(a.state_dict(), tmp_path / "koopman.pt")
    b = labelled_trainer()
    b.load_state_dict(torch.load(tmp_path / "koopman.pt", weights_only=False))
    assert run(a, 3, 4) == run(b, 3, 4)


def test_update_before_warm_up_and_bad_state_raise():
    trainer = labelled_trainer()
    with pytest.raises(RuntimeError, match="warm-up"):
        trainer.update(0)
    with pytest.raises(ValueError, match="format"):
        trainer.load_state_dict({"format": 99})
    other = KoopmanTrainer(
        KoopmanConfig(hidden_dims=(8,), replay_capacity=5 * 30, horizon=3, beta_anneal_iterations=100), 5, 3, 1
    )
    with pytest.raises(ValueError, match="does not match"):
        trainer.load_state_dict(other.state_dict())


def test_beta_anneals_linearly():
    trainer = labelled_trainer(beta_anneal_iterations=100)
    assert [trainer.beta(i) for i in (0, 50, 100, 1000)] == pytest.approx([0.4, 0.7, 1.0, 1.0])
    with pytest.raises(ValueError, match="beta_anneal_iterations is unset"):
        labelled_trainer(beta_anneal_iterations=None)


@pytest.mark.parametrize("kw", [dict(kind="edae"), dict(horizon=0), dict(learning_rate=0.0), dict(batch_size=0)])
def test_bad_config_raises(kw):
    with pytest.raises(ValueError):
        KoopmanConfig(**kw)
