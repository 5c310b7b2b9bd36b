# Tuned by sb3-mapf tune: study 'quickstart-small', trial 0, value(s) 0.399983.
# Base config: configs/quickstart.yaml. Tuned: k1, k2, k3, k4, k5, s1, s2.
name: quickstart
env:
  n_agents: 2
  map_name: env1
  max_steps: 30
  reward:
    k1: 10.0
    k2: 0.2
    k3: 0.2
    k4: 0.4
    k5: 0.8
    s1: 5.0
    s2: -0.2
algo:
  name: maddpg
  batch_size: 256
  learning_rate: 0.001
  learning_starts: 1000
  buffer_size: 100000
  actor_net: [64, 64]
  critic_net: [128, 128]
train:
  total_timesteps: 30000
  n_envs: 4
  num_cpus: 0
  seed: 0
  checkpoint_freq: 10000
  progress_bar: true
  torch_threads: 1
curriculum:
  enabled: true
  growth_steps: 4
  stages:
  - map_name: env1
    episodes: 300
    range_begin: [1, 2]
    range_end: [1, 3]
eval:
  maps: [env1]
  agents: [2]
  episodes: 30
  seed: 1000
  start_target_range: [1, 3]
render:
  map_name: env1
  n_agents: 2
  seed: 1000
  out: trajectory.png
