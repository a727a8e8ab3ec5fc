"""Training end to end: every variant on every task, the critic's latent,
checkpoints that survive interruption, clear errors, the divergence guard."""

import copy
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
import torch

from skoop.envs import TASKS
from skoop.rl.config import VARIANTS, apply_overrides, default_config
from skoop.rl.runner import SkoopRunner, rsl_rl_config
from skoop.rl.train import EXIT_DIVERGED, EXIT_INTERRUPTED, build, latest_checkpoint, load_config, train

from ..processes import default_sigint, ignore_sigint
from .tiny import TINY


def tiny(task="stand-dance", algo="skoop", *extra, run_dir=None):
    cfg = apply_overrides(default_config(task, algo), TINY + list(extra))
    cfg.run_dir = str(run_dir) if run_dir else None
    return cfg


@pytest.mark.parametrize("task", sorted(TASKS))
@pytest.mark.parametrize("algo", sorted(VARIANTS))
def test_every_variant_trains_on_every_task(task, algo, tmp_path):
    cfg = tiny(task, algo, "iterations=2", run_dir=tmp_path)
    assert train(cfg) == 0
    assert latest_checkpoint(tmp_path).name == "model_1.pt"
    assert (tmp_path / "config.yaml").is_file() and (tmp_path / "versions.json").is_file()
    assert any(p.name.startswith("events") for p in tmp_path.iterdir()), "TensorBoard logs"


def normalised_by_hand(k, states):
    """The states normalised with the trainer's statistics, which the warm-up made far from the identity."""
    mean, std = k.normalizer.statistics()
    assert k.normalizer.count > 0 and (std - 1).abs().max() > 0.1
    return ((states.double() - mean) / std).float()


def test_the_critic_gets_the_predicted_latent(tmp_path):
    runner = build(tiny(), tmp_path)
    runner.warm_up()
    alg, k = runner.alg, runner.alg.koopman
    assert alg.critic.predict
    obs = runner.env.get_observations()
    with torch.inference_mode():
        actions = alg.act(obs)
    latent = obs["koopman_latent"]
    assert latent.shape == (8, k.latent_dim) == (8, 3 * runner.task.frame_layout.dim)
    with torch.no_grad():
        want = k.model.step(k.model.encode(normalised_by_hand(k, obs["koopman"])), actions)
    torch.testing.assert_close(latent, want)
    assert torch.equal(obs["koopman_action"], actions)
    # the symmetric critic's input representation includes the latent's, in isotypic layout
    in_rep = alg.critic.mlp.in_rep
    assert in_rep.dim == runner.task.policy_layout.dim + runner.task.privileged_layout.dim + k.latent_dim


def test_the_bootstrap_value_predicts_with_a_sampled_action(tmp_path):
    runner = build(tiny(), tmp_path)
    alg, obs = runner.alg, runner.env.get_observations()
    with torch.inference_mode():
        torch.manual_seed(3)
        alg.compute_returns(obs)
        torch.manual_seed(3)
        sampled = alg.actor(obs, stochastic_output=True)
        mean = alg.actor(obs)
    assert torch.equal(obs["koopman_action"], sampled) and not torch.allclose(sampled, mean)


def test_predict_action_mean_makes_the_value_a_function_of_the_state(tmp_path):
    """With koopman.predict_action=mean the predicted latent reads the policy's
    mean action, so two draws in the same state get the same value; the replay
    still gets the actions taken."""
    runner = build(tiny("stand-dance", "skoop", "koopman.predict_action=mean"), tmp_path)
    runner.warm_up()
    alg, k = runner.alg, runner.alg.koopman
    k.update(0)  # B starts at zero, where no action reaches the latent
    assert np.abs(k.model.matrices()[1]).max() > 0
    obs = runner.env.get_observations()
    values, taken = [], []
    with torch.inference_mode():
        mean = alg.actor(obs)
        for seed in (1, 2):
            torch.manual_seed(seed)
            taken.append(alg.act(obs))
            values.append(alg.transition.values)
            torch.testing.assert_close(obs["koopman_action"], mean)
            want = k.model.step(k.model.encode(normalised_by_hand(k, obs["koopman"])), mean)
            torch.testing.assert_close(obs["koopman_latent"], want)
        assert not torch.allclose(taken[0], taken[1])
        torch.testing.assert_close(values[0], values[1])
        added = []
        k.add = lambda states, actions, starts: added.append(actions)
        alg.process_env_step(obs, torch.zeros(8), torch.zeros(8, dtype=torch.bool), {})
    assert len(added) == 1 and torch.equal(added[0], taken[1])
    # and the bootstrap value predicts with the mean action too
    with torch.inference_mode():
        alg.compute_returns(obs)
    torch.testing.assert_close(obs["koopman_action"], mean)


def test_the_sampled_action_makes_the_value_depend_on_the_draw(tmp_path):
    """The paper's choice (the default), for contrast with the test above."""
    runner = build(tiny(), tmp_path)
    runner.warm_up()
    runner.alg.koopman.update(0)  # B starts at zero, where no action reaches the latent
    alg, obs = runner.alg, runner.env.get_observations()
    values = []
    with torch.inference_mode():
        for seed in (1, 2):
            torch.manual_seed(seed)
            alg.act(obs)
            values.append(alg.transition.values)
    assert not torch.allclose(values[0], values[1])


def test_predict_action_must_be_sampled_or_mean():
    with pytest.raises(ValueError, match="predict_action must be one of"):
        tiny("stand-dance", "skoop", "koopman.predict_action=median")


def test_the_warm_up_fills_the_koopman_replay(tmp_path, capsys):
    runner = build(tiny(), tmp_path)  # 8 envs x 8 steps a rollout; 800 env-steps of replay
    k = runner.alg.koopman
    assert runner.warm_up() == 13 and k.replay_full and k.replay.steps_added == 13 * 8
    assert "filling the replay (800 env-steps) with 13 rollout(s)" in capsys.readouterr().out
    assert runner.warm_up() == 0
    too_big = build(tiny("stand-dance", "skoop", "koopman.batch_size=1000"), tmp_path / "big")
    with pytest.raises(RuntimeError, match="fewer than a minibatch of 1000: raise koopman.replay_capacity"):
        too_big.warm_up()


def test_push_door_states_reach_the_ecdae_in_normalised_units(tmp_path):
    """The door's side flag is the same in every training state; the mirrored
    statistics must not blow it up (they once gave inputs of 5000)."""
    runner = build(tiny("push-door", "skoop"), tmp_path)
    runner.warm_up()
    k = runner.alg.koopman
    x = k.normalizer(torch.as_tensor(runner.task.last_obs["koopman"]))
    assert x.abs().max() < 10


def test_the_replay_weights_anneal_over_the_run(tmp_path):
    assert (
        build(tiny("stand-dance", "skoop", "iterations=7"), tmp_path / "a").alg.koopman.cfg.beta_anneal_iterations == 7
    )
    fixed = build(tiny("stand-dance", "skoop", "iterations=7", "koopman.beta_anneal_iterations=20000"), tmp_path / "b")
    assert fixed.alg.koopman.cfg.beta_anneal_iterations == 20000


def test_nopred_critic_gets_the_current_latent(tmp_path):
    runner = build(tiny("stand-dance", "skoop-nosym-nopred"), tmp_path)
    runner.warm_up()
    obs = runner.env.get_observations()
    with torch.inference_mode():
        runner.alg.act(obs)
    k = runner.alg.koopman
    with torch.no_grad():
        torch.testing.assert_close(obs["koopman_latent"], k.model.encode(normalised_by_hand(k, obs["koopman"])))


def assert_same(a, b, path=""):
    if isinstance(a, dict):
        assert set(a) == set(b), path
        for key in a:
            assert_same(a[key], b[key], f"{path}.{key}")
    elif isinstance(a, (list, tuple)):
        assert len(a) == len(b), path
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            assert_same(x, y, f"{path}[{i}]")
    elif torch.is_tensor(a):
        assert torch.equal(a, b), path
    elif isinstance(a, np.ndarray):
        np.testing.assert_array_equal(a, b, err_msg=path)
    else:
        assert a == b, path


def test_a_resumed_run_has_the_state_it_was_saved_with(tmp_path):
    cfg = tiny(run_dir=tmp_path)
    cfg.iterations = 3
    assert train(cfg) == 0
    saved = torch.load(latest_checkpoint(tmp_path), weights_only=False)
    runner = build(load_config(tmp_path), tmp_path)
    runner.load(str(latest_checkpoint(tmp_path)))
    assert runner.current_learning_iteration == 2
    # the wall-time curves count on from the learning time so far
    assert saved["elapsed"]["time"] > 0 and saved["elapsed"]["steps"] == 3 * cfg.num_envs * cfg.ppo.num_steps_per_env
    assert (runner.logger.tot_time, runner.logger.tot_timesteps) == (
        saved["elapsed"]["time"],
        saved["elapsed"]["steps"],
    )
    assert_same(runner.alg.save(), saved["alg"])
    assert runner.task.training_state() == saved["task"]
    assert torch.equal(torch.get_rng_state(), saved["rng"]["torch"])
    # the rebuilt envs start new episodes, and so do their trajectories in the replay
    assert runner.alg._episode_starts.all()
    obs = runner.env.get_observations()
    with torch.inference_mode():
        for _ in range(3):
            obs, rewards, dones, extras = runner.env.step(runner.alg.act(obs))
            runner.alg.process_env_step(obs, rewards, dones, extras)
    assert (runner.alg.koopman.replay.state_dict()["steps_in_episode"] <= 3).all()


@pytest.mark.parametrize("stop", ["SIGINT", "SIGTERM in the background"])
def test_kill_and_resume(tmp_path, stop):
    """Ctrl-C, or SIGTERM where SIGINT is ignored (a background job, a
    scheduler's stop), mid-run writes a checkpoint; --resume continues to the total."""
    cmd = [
        sys.executable,
        "-m",
        "skoop.cli",
        "train",
        "--run-dir",
        str(tmp_path),
        "--iterations",
        "200",
        *TINY,
        "save_interval=1000",
    ]
    background = stop != "SIGINT"
    proc = subprocess.Popen(
        cmd,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        env={**os.environ, "PYTHONUNBUFFERED": "1"},
        preexec_fn=ignore_sigint if background else default_sigint,
    )
    lines = []
    for line in proc.stdout:
        lines.append(line)
        if line.startswith("[it     3/"):
            proc.send_signal(signal.SIGTERM if background else signal.SIGINT)
            break
    out, _ = proc.communicate(timeout=120)
    assert proc.returncode == EXIT_INTERRUPTED, "".join(lines) + out
    ckpt = latest_checkpoint(tmp_path)
    done = torch.load(ckpt, weights_only=False)["iter"] + 1
    assert done >= 3
    resumed = subprocess.run(
        [sys.executable, "-m", "skoop.cli", "train", "--resume", str(tmp_path), "--iterations", str(done + 2)],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert resumed.returncode == 0, resumed.stdout + resumed.stderr
    assert f"iteration {done} done" in resumed.stdout and f"[it {done + 2:>5}/{done + 2}]" in resumed.stdout
    assert torch.load(latest_checkpoint(tmp_path), weights_only=False)["iter"] == done + 1


def test_a_resume_removes_what_a_save_killed_midway_left(tmp_path, capsys):
    """A kill during atomic_save leaves `.model_6.pt.<random>.tmp` (issue 19):
    the next start of the run deletes it, and nothing else."""
    cfg = tiny(run_dir=tmp_path)
    cfg.iterations = 1
    assert train(cfg) == 0
    stale = [tmp_path / ".model_6.pt.k3j2_x.tmp", tmp_path / ".latest.pt.a8Bq1.tmp"]
    for p in stale:
        p.write_bytes(b"half a checkpoint")
    kept = sorted(p.name for p in tmp_path.iterdir())
    cfg = load_config(tmp_path)
    cfg.iterations = 2
    assert train(cfg, resume=tmp_path) == 0
    assert not any(p.exists() for p in stale)
    assert "removed 2 unfinished write(s)" in capsys.readouterr().out
    assert set(kept) - {p.name for p in stale} <= {p.name for p in tmp_path.iterdir()}


def test_corrupt_and_missing_checkpoints_give_clear_errors(tmp_path):
    cfg = tiny(run_dir=tmp_path)
    cfg.iterations = 1
    train(cfg)
    runner = build(load_config(tmp_path), tmp_path)
    ckpt = latest_checkpoint(tmp_path)
    ckpt.write_bytes(ckpt.read_bytes()[:1000])
    with pytest.raises(ValueError, match="corrupt"):
        runner.load(str(ckpt))
    with pytest.raises(FileNotFoundError, match="no checkpoint"):
        runner.load(str(tmp_path / "model_99.pt"))
    torch.save({"format": 1, "iter": 0}, ckpt)  # the format's mark, but not a skoop checkpoint's contents
    with pytest.raises(ValueError, match="is incomplete: it lacks alg, task, rng"):
        runner.load(str(ckpt))
    for elsewhere in ("../other/model_1.pt", str(tmp_path.parent / "model_1.pt"), 7):
        torch.save({"file": elsewhere, "iter": 0}, tmp_path / "latest.pt")
        with pytest.raises(ValueError, match="not a checkpoint file in the run directory"):
            latest_checkpoint(tmp_path)
    (tmp_path / "latest.pt").unlink()
    with pytest.raises(FileNotFoundError, match="latest.pt"):
        latest_checkpoint(tmp_path)
    with pytest.raises(FileNotFoundError, match="config.yaml"):
        load_config(tmp_path / "elsewhere")


@pytest.mark.parametrize(
    "text, match",
    [
        ("task: [unclosed", "is not valid YAML"),
        ("", "found nothing"),
        ("- a\n- b\n", "found a value of type list"),
        ("42\n", "found a value of type int"),
    ],
    ids=["broken", "empty", "list", "scalar"],
)
def test_a_broken_config_yaml_is_named_not_a_traceback(tmp_path, text, match):
    cfg = tiny(run_dir=tmp_path)
    cfg.iterations = 1
    assert train(cfg) == 0
    (tmp_path / "config.yaml").write_text(text)
    with pytest.raises(ValueError, match=f"the run's config {tmp_path / 'config.yaml'} .*{match}"):
        train(cfg, resume=tmp_path)


@pytest.mark.parametrize("edit", ["model.hidden_dims", "algo"])
def test_a_config_yaml_edited_away_from_its_checkpoint_is_named(tmp_path, edit):
    """Torch's size-mismatch traceback became a one-line error (issue 19)."""
    import yaml

    cfg = tiny(run_dir=tmp_path)
    cfg.iterations = 1
    assert train(cfg) == 0
    data = yaml.safe_load((tmp_path / "config.yaml").read_text())
    if edit == "algo":
        data["algo"] = "ppo"
    else:
        data["model"]["hidden_dims"] = [8]
    (tmp_path / "config.yaml").write_text(yaml.safe_dump(data))
    with pytest.raises(ValueError, match="does not fit the networks its run's config.yaml describes"):
        train(load_config(tmp_path), resume=tmp_path)


def test_a_checkpoint_with_nan_weights_is_refused_by_resume_and_export(tmp_path):
    from skoop.rl.export import export

    cfg = tiny(run_dir=tmp_path)
    cfg.iterations = 1
    assert train(cfg) == 0
    ckpt = latest_checkpoint(tmp_path)
    state = torch.load(ckpt, weights_only=False)
    first = next(iter(state["alg"]["actor_state_dict"]))
    state["alg"]["actor_state_dict"][first].fill_(float("nan"))
    torch.save(state, ckpt)
    with pytest.raises(ValueError, match="holds non-finite weights"):
        export(tmp_path)
    assert not (tmp_path / "exported" / "policy.onnx").exists()
    cfg = load_config(tmp_path)
    cfg.iterations = 2
    with pytest.raises(ValueError, match="holds non-finite weights"):
        train(cfg, resume=tmp_path)


@pytest.mark.skipif(not os.path.exists("/proc/meminfo"), reason="the check reads Linux's MemAvailable")
@pytest.mark.parametrize(
    "setting", ["ppo.num_steps_per_env=100000000", "koopman.latent_multiplier=100000", "koopman.batch_size=100000000"]
)
def test_a_setting_too_large_for_memory_is_named_before_training(tmp_path, setting):
    """They passed validation and crashed later, the last one only after the
    whole warm-up (issue 19)."""
    cfg = tiny("stand-dance", "skoop", setting, run_dir=tmp_path)
    with pytest.raises(ValueError, match=f"{setting} needs about .* GiB, more than the .* GiB available"):
        build(cfg, tmp_path)


def after_optimizer_steps(monkeypatch, update, hook):
    """In the `update`-th PPO update of the run, call hook(alg, k) after its
    k-th optimizer step (k from 1)."""
    from rsl_rl.algorithms import PPO

    real, calls = PPO.update, {"n": 0}

    def update_with_hook(self):
        calls["n"] += 1
        if calls["n"] != update:
            return real(self)
        step, steps = self.optimizer.step, {"n": 0}

        def hooked_step(*args, **kwargs):
            out = step(*args, **kwargs)
            steps["n"] += 1
            hook(self, steps["n"])
            return out

        self.optimizer.step = hooked_step
        try:
            return real(self)
        finally:
            del self.optimizer.step

    monkeypatch.setattr(PPO, "update", update_with_hook)


@pytest.mark.parametrize("where", ["last minibatch", "first minibatch"])
def test_a_diverging_run_stops_with_the_last_good_state(tmp_path, monkeypatch, where):
    """NaN weights and std from the third iteration's last optimizer step, or
    from its first, which the next minibatch's sampling then meets."""

    def to_nan(alg, step):
        if step == (1 if where == "first minibatch" else 2):  # TINY: 2 minibatches
            with torch.no_grad():
                alg.actor.mlp[0].weight.fill_(float("nan"))
                alg.actor.distribution.std_param.fill_(float("nan"))

    after_optimizer_steps(monkeypatch, 3, to_nan)
    cfg = tiny("stand-dance", "ppo", run_dir=tmp_path)
    cfg.iterations = 10
    assert train(cfg) == EXIT_DIVERGED
    good = torch.load(tmp_path / "last_good.pt", weights_only=False)
    assert good["iter"] == 1, "the state after the second (last finite) iteration"
    assert all(torch.isfinite(v).all() for v in good["alg"]["actor_state_dict"].values())


def test_a_simulation_that_blows_up_stops_the_run_as_a_divergence(tmp_path, monkeypatch):
    """NaN observations from the env in the third rollout: the run stops with
    the last good state, as for a non-finite update, not with a traceback."""
    from skoop.envs import LeggedTask

    cfg = tiny("stand-dance", "ppo", run_dir=tmp_path)
    cfg.iterations = 10
    real_step, calls, steps = LeggedTask.step, {"n": 0}, cfg.ppo.num_steps_per_env

    def blowing_up(self, actions):
        obs, *rest = real_step(self, actions)
        calls["n"] += 1
        if calls["n"] > 2 * steps + steps // 2:  # half-way through the third rollout
            obs = {**obs, "policy": np.full_like(obs["policy"], np.nan)}
        return (obs, *rest)

    monkeypatch.setattr(LeggedTask, "step", blowing_up)
    assert train(cfg) == EXIT_DIVERGED
    assert torch.load(tmp_path / "last_good.pt", weights_only=False)["iter"] == 1


def test_a_missing_gpu_is_named_before_anything_is_built(tmp_path, monkeypatch):
    monkeypatch.setattr(torch.cuda, "is_available", lambda: False)
    with pytest.raises(ValueError, match="torch sees no CUDA device .*--device cpu"):
        build(tiny("stand-dance", "skoop", "device=cuda"), tmp_path)
    monkeypatch.setattr(torch.cuda, "is_available", lambda: True)
    monkeypatch.setattr(torch.cuda, "device_count", lambda: 1)
    with pytest.raises(ValueError, match=r"--device cuda:2: torch sees 1 CUDA device\(s\), numbered from 0"):
        build(tiny("stand-dance", "skoop", "device=cuda:2"), tmp_path)


def test_train_config_maps_onto_rsl_rl(tmp_path):
    runner = build(tiny("push-door", "ppo-eqic"), tmp_path)
    rc = rsl_rl_config(tiny("push-door", "ppo-eqic"), runner.task)
    assert rc["obs_groups"] == {"actor": ["policy"], "critic": ["policy", "privileged"]}
    assert type(runner.alg.actor.distribution).__name__ == "TiedGaussianDistribution"
    assert runner.alg.actor.distribution.std_param.shape == (6,)


@pytest.mark.parametrize("algo", ["ppo", "skoop"])
def test_exported_onnx_matches_the_torch_policy(algo, tmp_path):
    import json

    import onnxruntime

    from skoop.rl.export import export, load_actor

    cfg = tiny("stand-dance", algo, run_dir=tmp_path)
    cfg.iterations = 1
    train(cfg)
    onnx_path, json_path = export(tmp_path)
    assert sorted(p.name for p in onnx_path.parent.iterdir()) == ["policy.json", "policy.onnx"], (
        "one self-contained graph"
    )
    actor, task, _ = load_actor(tmp_path)
    x = torch.randn(5, task.policy_layout.dim)
    from tensordict import TensorDict

    with torch.no_grad():
        want = actor(TensorDict({"policy": x}, batch_size=[5])).numpy()
    sess = onnxruntime.InferenceSession(str(onnx_path))
    one_by_one = np.concatenate(
        [sess.run(None, {sess.get_inputs()[0].name: x[i : i + 1].numpy()})[0] for i in range(5)]
    )
    np.testing.assert_allclose(one_by_one, want, rtol=1e-5, atol=1e-6)
    batched = sess.run(None, {sess.get_inputs()[0].name: x.numpy()})[0]  # the batch axis is free
    np.testing.assert_allclose(batched, want, rtol=1e-5, atol=1e-6)
    import onnx

    ops = {n.op_type for n in onnx.load(str(onnx_path)).graph.node}
    assert "Gather" not in ops and "Concat" not in ops, f"symmetry code leaked into the graph: {ops}"
    spec = json.loads(json_path.read_text())
    assert spec["input"]["dim"] == task.policy_layout.dim and len(spec["output"]["joint_names"]) == 12
    assert sum(f["dim"] for f in spec["input"]["fields"]) == spec["input"]["dim"]


def test_a_short_skoop_run_learns(tmp_path):
    """skoop on stand-dance at the CPU default (64 envs), fixed seed: the mean
    episode return of the last iterations is well above that of the first ones.
    The penalties' curriculum is held at its start, so that the return measures
    what was learned: a step of it lowers the return (seed 3 with it: 0.074 ->
    0.065, its scale stepped from 0.1 to 0.3 at the end). Measured 2026-12-21,
    held (iterations 5-10 -> last 5 of 40): seed 1 0.071 -> 0.177; seeds 0, 2, 3:
    0.069 -> 0.122, 0.070 -> 0.214, 0.074 -> 0.193."""
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    cfg = default_config("stand-dance", "skoop")
    cfg.seed, cfg.iterations, cfg.run_dir = 1, 40, str(tmp_path)
    cfg.env.reward_curriculum.threshold = 1e9  # never reached: the penalty scale stays at its start
    assert train(cfg) == 0
    events = EventAccumulator(str(next(tmp_path.glob("events*"))))
    events.Reload()
    returns = np.array([e.value for e in events.Scalars("Training/mean_reward")])
    assert len(returns) == 40
    early, late = returns[4:10].mean(), returns[-5:].mean()  # iterations 5-10: episodes have settled
    assert late > 1.5 * early, (early, late, returns.round(4).tolist())


@pytest.mark.parametrize("background", [True, False], ids=["background", "serial"])
def test_minibatches_see_the_latent_of_the_koopman_model_the_rollout_used(tmp_path, background):
    """PPO's minibatches get the latent of the Koopman model as it stands when
    PPO's update begins, as if recomputed in every minibatch, also while the
    Koopman trainer updates that model on its own thread."""
    runner = build(tiny("stand-dance", "skoop", f"koopman.background_update={str(background).lower()}"), tmp_path)
    runner.warm_up()
    alg = runner.alg
    seen, frozen = [], {}
    real_forward, real_update = type(alg.critic).forward, alg.update

    def update():
        frozen["model"], frozen["normalizer"] = copy.deepcopy(alg.koopman.model), copy.deepcopy(alg.koopman.normalizer)
        return real_update()

    def spy(self, obs, *args, **kw):
        if self.stored_latent_is_current:  # inside PPO's epochs
            with torch.no_grad():
                want = frozen["model"].predict_latent(frozen["normalizer"](obs["koopman"]), obs["koopman_action"])
            seen.append((obs["koopman_latent"].clone(), want))
        return real_forward(self, obs, *args, **kw)

    alg.update = update
    type(alg.critic).forward = spy
    try:
        runner.learn(1)
    finally:
        type(alg.critic).forward = real_forward
    assert len(seen) == alg.num_learning_epochs * alg.num_mini_batches
    for stored, recomputed in seen:
        torch.testing.assert_close(stored, recomputed)
    assert not alg.critic.stored_latent_is_current
    after = dict(alg.koopman.model.named_parameters())
    assert any(not torch.equal(p, after[n]) for n, p in frozen["model"].named_parameters()), (
        "the Koopman model was updated"
    )


def test_minibatches_read_the_latent_each_value_was_computed_with(tmp_path):
    """Through a rollout the Koopman normaliser's statistics stay fixed, so the
    latent that went into each stored value is the one PPO's update reads;
    the rollout's states join the statistics for the next one."""
    runner = build(tiny(), tmp_path)
    runner.warm_up()
    alg, norm = runner.alg, runner.alg.koopman.normalizer
    count = float(norm.count)
    latents, stats = [], []
    real_act = alg.act

    def act(obs):
        actions = real_act(obs)
        latents.append(obs["koopman_latent"].clone())
        stats.append(tuple(t.clone() for t in norm.statistics()))
        return actions

    alg.act = act
    runner.learn(1)
    steps = alg.storage.num_transitions_per_env
    assert len(latents) == steps
    for mean, std in stats[1:]:
        assert torch.equal(mean, stats[0][0]) and torch.equal(std, stats[0][1])
    assert torch.equal(alg.storage.observations["koopman_latent"], torch.stack(latents))
    assert float(norm.count) == count + steps * runner.env.num_envs


def test_the_background_koopman_update_trains_exactly_as_the_serial_one(tmp_path):
    states = []
    for background in ("true", "false"):
        torch.manual_seed(0)
        runner = build(tiny("stand-dance", "skoop", f"koopman.background_update={background}"), tmp_path / background)
        runner.warm_up()
        runner.learn(3)
        assert (getattr(runner.alg, "_worker", None) is not None) == (background == "true"), "where the update ran"
        states.append(runner.alg.save())
    assert_same(states[0], states[1])


@pytest.mark.parametrize("resumed", [False, True])
def test_an_interrupt_inside_an_update_checkpoints_the_last_finished_iteration(tmp_path, monkeypatch, resumed):
    """Ctrl-C after the first optimizer step of an update: its half-applied
    update is dropped, the checkpoint is the learner after the iteration
    before (also when that one is the checkpoint the run resumed from)."""
    after = {}
    remember = SkoopRunner._remember_good_state
    monkeypatch.setattr(
        SkoopRunner,
        "_remember_good_state",
        lambda r, it, *a: (remember(r, it, *a), after.update({it: copy.deepcopy(r.alg.save())})),
    )
    if resumed:  # a run stopped after two iterations, resumed, and interrupted in its first update
        cfg = tiny(run_dir=tmp_path)
        cfg.iterations = 2
        assert train(cfg) == 0
        after[1] = torch.load(tmp_path / "model_1.pt", weights_only=False)["alg"]

    def interrupt(alg, step):
        raise KeyboardInterrupt

    after_optimizer_steps(monkeypatch, 1 if resumed else 3, interrupt)
    cfg = tiny(run_dir=tmp_path)
    cfg.iterations = 10
    assert train(cfg, resume=tmp_path if resumed else None) == EXIT_INTERRUPTED
    saved = torch.load(latest_checkpoint(tmp_path), weights_only=False)
    assert saved["iter"] == 1 and latest_checkpoint(tmp_path).name == "model_1.pt"
    for key in ("actor_state_dict", "critic_state_dict", "optimizer_state_dict"):
        assert_same(saved["alg"][key], after[1][key], key)
    assert_same(saved["alg"]["koopman"]["model"], after[1]["koopman"]["model"], "koopman")
    assert saved["alg"]["koopman"]["replay"] is not None, "the replay as it is now"
    # the statistics of iteration 1, with the interrupted rollout's states (in the replay too) staged
    normalizer = saved["alg"]["koopman"]["normalizer"]
    assert torch.equal(normalizer["count"], after[1]["koopman"]["normalizer"]["count"])
    assert normalizer["_extra_state"]["staged_count"] == cfg.num_envs * cfg.ppo.num_steps_per_env


def test_an_interrupted_update_waits_for_the_koopman_thread(tmp_path, monkeypatch):
    """Ctrl-C during PPO's update: the Koopman minibatches on the other thread
    finish before the interrupt propagates (to the checkpoint at exit); an
    error there propagates as itself."""
    from rsl_rl.algorithms import PPO

    runner = build(tiny(), tmp_path)
    runner.warm_up()
    runner.learn(1)  # the rollout storage now holds a batch to update on
    alg, real = runner.alg, runner.alg.koopman.update
    finished = []

    def slow_update(iteration):
        time.sleep(0.5)
        out = real(iteration)
        finished.append(iteration)
        return out

    def interrupted(self):
        raise KeyboardInterrupt

    monkeypatch.setattr(alg.koopman, "update", slow_update)
    monkeypatch.setattr(PPO, "update", interrupted)
    with pytest.raises(KeyboardInterrupt):
        alg.update()
    assert finished == [alg.iteration]

    def diverging(iteration):
        raise FloatingPointError("Koopman loss became nan at update 7")

    monkeypatch.setattr(alg.koopman, "update", diverging)
    monkeypatch.setattr(PPO, "update", lambda self: ({"value": 0.0}, {}))
    with pytest.raises(FloatingPointError, match="Koopman loss became nan"):
        alg.update()


@pytest.mark.parametrize("layout", ["source checkout", "installed inside another repository"])
def test_versions_record_skoops_own_git_state_only(tmp_path, monkeypatch, layout):
    import skoop.rl.train as train_module

    repo = tmp_path / "repo"
    inner = repo / ("python/skoop/rl" if layout == "source checkout" else "lib/python3.11/site-packages/skoop/rl")
    inner.mkdir(parents=True)
    (inner.parent / "__init__.py").write_text("")
    (inner / "train.py").write_text("")
    subprocess.run(["git", "init", "-q", str(repo)], check=True)
    subprocess.run(
        [
            "git",
            "-C",
            str(repo),
            "-c",
            "user.name=t",
            "-c",
            "user.email=t@t",
            "commit",
            "-q",
            "--allow-empty",
            "-m",
            "x",
        ],
        check=True,
    )
    monkeypatch.setattr(train_module, "__file__", str(inner / "train.py"))
    versions = train_module._versions()
    if layout == "source checkout":
        assert train_module.source_checkout() == repo.resolve() and len(versions["git_commit"]) == 40
    else:
        assert train_module.source_checkout() is None and "git_commit" not in versions


@pytest.mark.parametrize("schedule", ["fixed", "adaptive"])
def test_resume_runs_the_learning_rates_it_writes_to_config_yaml(tmp_path, schedule):
    """A learning rate set on --resume is the one that runs (it went into
    config.yaml, but the optimisers kept the checkpoint's); an adaptive
    schedule without a new rate keeps the rate it had reached."""
    cfg = tiny("stand-dance", "skoop", "iterations=2", f"ppo.schedule={schedule}", run_dir=tmp_path)
    assert train(cfg) == 0
    reached = torch.load(latest_checkpoint(tmp_path), weights_only=False)["alg"]["optimizer_state_dict"][
        "param_groups"
    ][0]["lr"]

    def resume(iterations, *overrides):
        cfg = apply_overrides(load_config(tmp_path), [f"iterations={iterations}", *overrides])
        assert train(cfg, resume=tmp_path) == 0
        state = torch.load(latest_checkpoint(tmp_path), weights_only=False)["alg"]
        return state["optimizer_state_dict"]["param_groups"][0]["lr"], state["koopman"]["optimizer"]["param_groups"][0][
            "lr"
        ]

    ppo_lr, koopman_lr = resume(3)
    assert koopman_lr == load_config(tmp_path).koopman.learning_rate
    if schedule == "fixed":
        assert ppo_lr == load_config(tmp_path).ppo.learning_rate
    else:  # the adaptive rate moves on from where it was (one more iteration of its own rule)
        assert ppo_lr in (reached, max(1e-5, reached / 1.5), min(1e-2, reached * 1.5))
    ppo_lr, koopman_lr = resume(4, "ppo.learning_rate=0.000123", "koopman.learning_rate=0.000456")
    assert koopman_lr == 0.000456 and load_config(tmp_path).koopman.learning_rate == 0.000456
    if schedule == "fixed":
        assert ppo_lr == 0.000123
    else:  # restarted from the new rate, then one iteration of the adaptive rule
        assert ppo_lr in (0.000123, max(1e-5, 0.000123 / 1.5), min(1e-2, 0.000123 * 1.5))
