# The paper's scale for push-door (8192 envs x 24 steps; reference iterations and
# save interval), for a big machine: skoop train --task push-door --algo VARIANT --config configs/paper/push-door.yaml
# Any setting of skoop.rl.config.TrainConfig may appear here, nested as in config.yaml.
num_envs: 8192
iterations: 20000
save_interval: 100
torch_threads: 8
env:
  reward_curriculum:
    initial: 0.4
