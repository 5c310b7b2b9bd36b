# Small enough to train and evaluate on 2 CPU cores in a few minutes, big enough to beat
# a random policy on env1: 2 robots on the open map, short start-target distances that
# grow during training, small networks.
name: quickstart
env:
  n_agents: 2
  map_name: env1
  max_steps: 100
algo:
  name: maddpg
  batch_size: 256
  learning_rate: 0.001
  buffer_size: 100000
  actor_net: [64, 64]
  critic_net: [128, 128]
train:
  total_timesteps: 20000
  n_envs: 4
  num_cpus: 0
  seed: 0
  checkpoint_freq: 10000
  progress_bar: true
curriculum:
  enabled: true
  growth_steps: 4
  stages:
    - {map_name: env1, episodes: 200, range_begin: [1, 3], range_end: [2, 6]}
eval:
  maps: [env1]
  agents: [2]
  episodes: 20
  seed: 12345
  start_target_range: [2, 6]
render:
  map_name: env1
  n_agents: 2
  seed: 0
  out: trajectory.png
