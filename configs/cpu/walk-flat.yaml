# The CPU recipe for walk-flat (four-legged walking; not a task of the paper: a check
# that skoop learns locomotion at CPU scale) on a 2-core, no-GPU machine, the same for
# every variant:
#   skoop train --task walk-flat --algo VARIANT --config configs/cpu/walk-flat.yaml
# It changes the learner only, as the paper tasks' presets do. See README "Results on a
# laptop CPU" for what it reaches.
num_envs: 256
iterations: 1500
save_interval: 50
torch_threads: 1
env:
  sim_threads: 0  # all cores; two runs side by side go faster with 1 each
ppo:
  schedule: adaptive  # legged_gym's
  learning_rate: 1.0e-3  # the adaptive schedule's start, for every variant
  gamma: 0.99  # legged_gym's
model:
  hidden_dims: [256, 128, 64]  # as the other CPU presets: the PPO update is the largest cost
