# The recipe that learns on 2 shared CPU cores in ~10-20 min (docs/LEARNING.md has the measurements):
# 3 robots trained through env1 -> env5, evaluated with 3, 4 and 6 on env1-env5 + unknown.
# Measured: it reaches the A* expert's level (identical to the expert on every evaluation episode);
# plain MADDPG at the same budget reaches no target at all. It does NOT beat the expert: see
# docs/LEARNING.md for what was tried to move the actor past it (bc_coef 0.05, Gaussian exploration).
#
# What makes it work at this budget is the A* guide that mapf_v0 already puts in every observation
# (personal[7:16], one-hot expert direction), used env-agnostically through expert_action_slice:
#   * warm-up with the guide's action in 80 % of the slots (20 % uniform random) instead of 100 % random,
#   * a behaviour-cloning pretrain of the shared actor on those observations before the first RL update,
#   * a TD3+BC-style cross-entropy term in every actor loss, scaled by mean |Q|, so that the critic can
#     move the actor away from the guide only where that pays (yield / sidestep).
# Small networks, batch 256, one update per 4 vec steps and one torch thread keep an update cheap.
name: recipe
env:
  n_agents: 3
  map_name: env1
  max_steps: 100
algo:
  name: maddpg
  action_scheme: gumbel_softmax
  batch_size: 256
  learning_rate: 0.001
  learning_starts: 6000
  train_freq: 4
  gradient_steps: 1
  buffer_size: 200000
  actor_net: [128, 128]
  critic_net: [256, 256]
  kwargs:
    expert_action_slice: [7, 16]
    warmup_expert_prob: 0.8
    bc_pretrain_steps: 500
    bc_coef: 0.5
train:
  total_timesteps: 90000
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
    - {map_name: env1, episodes: 120, range_begin: [2, 6], range_end: [4, 10]}
    - {map_name: env2, episodes: 120, range_begin: [3, 8], range_end: [4, 12]}
    - {map_name: env3, episodes: 120, range_begin: [4, 10], range_end: [4, 14]}
    - {map_name: env4, episodes: 120, range_begin: [4, 12], range_end: [4, 14]}
    - {map_name: env5, episodes: 120, range_begin: [4, 14], range_end: [4, 14]}
eval:
  maps: [env1, env2, env3, env4, env5]
  agents: [4]
  episodes: 50
  seed: 12345
  start_target_range: [4, 14]
render:
  enabled: false
