# Baselines side by side (sb3-mapf benchmark): every method gets the same environment-step
# budget (train.total_timesteps), the same seeds and the same evaluation episodes.
name: benchmark
env:
  n_agents: 3
  map_name: env1
  max_steps: 100
algo:
  name: maddpg
  batch_size: 256
  learning_rate: 0.001
  buffer_size: 200000
  actor_net: [128, 128]
  critic_net: [256, 256]
train:
  total_timesteps: 200000
  n_envs: 4
  num_cpus: 0
  checkpoint_freq: 0
  progress_bar: false
  verbose: 0
curriculum:
  enabled: true
  growth_steps: 5
  stages:
    - {map_name: env1, episodes: 400, range_begin: [1, 4], range_end: [2, 8]}
    - {map_name: env2, episodes: 400, range_begin: [2, 8], range_end: [3, 10]}
    - {map_name: env3, episodes: 400, range_begin: [3, 10], range_end: [4, 12]}
    - {map_name: env4, episodes: 400, range_begin: [4, 12], range_end: [5, 14]}
    - {map_name: env5, episodes: 400, range_begin: [5, 14], range_end: [6, 16]}
eval:
  maps: [env1, env2, env3, env4, env5]
  agents: [4]
  episodes: 100
  seed: 12345
render:
  enabled: false
benchmark:
  methods: [astar, random, ppo, dqn, ddpg, td3, maddpg, maddpg_gumbel, matd3]
  seeds: [0, 1, 2]
