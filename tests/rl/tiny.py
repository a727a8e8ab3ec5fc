"""Settings that make a training run take a second or two (8 envs, tiny networks)."""

TINY = [
    "num_envs=8",
    "ppo.num_steps_per_env=8",
    "ppo.num_mini_batches=2",
    "ppo.num_learning_epochs=1",
    "model.hidden_dims=16,16",
    "koopman.hidden_dims=16,16",
    "koopman.batch_size=32",
    "koopman.minibatches_per_iteration=2",
    "koopman.replay_capacity=800",
]
