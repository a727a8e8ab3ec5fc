# The paper's scale for stand-dance (8192 envs x 24 steps; reference iterations and
# save interval), for a big machine: skoop train --task stand-dance --algo VARIANT --config configs/paper/stand-dance.yaml
# Any setting of skoop.rl.config.TrainConfig may appear here, nested as in config.yaml.
num_envs: 8192
iterations: 30000
save_interval: 300
torch_threads: 8
env:
  reward_curriculum:
    initial: 0.6
