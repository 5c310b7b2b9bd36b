# Baselines side by side (sb3-mapf benchmark): every learner gets the same budget
# (train.total_timesteps agent-steps on the same vec env and curriculum), the same seeds,
# and is evaluated on the same episodes (eval.seed...). 3 robots trained, 4 evaluated,
# as in the paper's Tables 3-4.
#
# Budget: 150k agent-steps = 50k env steps of 3 agents = 12.5k vec steps of 4 copies; with
# 60-step episodes that is >= 833 episodes, so the five 150-episode stages all run. One
# gradient step (256 joint transitions) every 4 vec steps keeps a MADDPG run near 10-15 min
# on 2 idle cores (a gradient step of the 3-agent central critic costs ~0.2-0.5 s there).
name: benchmark
env:
  n_agents: 3
  map_name: env1
  max_steps: 60
algo:
  name: maddpg
  # the paper's scheme for every MADDPG-family method but maddpg_gumbel, whose name fixes its own
  action_scheme: gaussian_argmax
  batch_size: 256
  learning_rate: 0.001
  learning_starts: 3000
  train_freq: 4
  gradient_steps: 1
  buffer_size: 200000
  actor_net: [128, 128]
  critic_net: [256, 256]
train:
  total_timesteps: 150000
  n_envs: 4
  num_cpus: 0
  checkpoint_freq: 0
  progress_bar: false
  verbose: 0
  torch_threads: 1
curriculum:
  enabled: true
  growth_steps: 5
  stages:
    - {map_name: env1, episodes: 150, range_begin: [1, 3], range_end: [2, 6]}
    - {map_name: env2, episodes: 150, range_begin: [2, 6], range_end: [3, 8]}
    - {map_name: env3, episodes: 150, range_begin: [3, 8], range_end: [4, 10]}
    - {map_name: env4, episodes: 150, range_begin: [4, 10], range_end: [4, 12]}
    - {map_name: env5, episodes: 150, range_begin: [4, 12], range_end: [4, 14]}
eval:
  maps: [env1, env2, env3, env4, env5]
  agents: [4]
  episodes: 100
  seed: 12345
  start_target_range: [4, 14]
render:
  enabled: false
benchmark:
  methods: [astar, random, ppo, dqn, ddpg, td3, maddpg, maddpg_gumbel, matd3]
  seeds: [0, 1, 2]
  # per learned method, over its defaults in sb3_mapf.methods.METHODS
  method_kwargs:
    ppo: {learning_rate: 0.0003}
    dqn: {learning_rate: 0.0005, target_update_interval: 2000}
