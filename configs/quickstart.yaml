# The recipe in small (configs/recipe.yaml, docs/journal/2026-12-13-yield-guide-recipe.md): 3 robots trained through the five
# maps env1 -> env5 with the yield guide, then evaluated with 3 and 4 robots on the maps with walls
# and drawn with 4 robots on env4 (a corridor and a 1-wide door). About 2 minutes on 2 CPU cores.
#   * env.guide: yield -- the observation's expert one-hot (OBS_LAYOUT.expert) is the A* move made safe
#     against the agents in view, a decentralized rule under which agents never collide;
#   * the guide used through the observation's expert slice (read from the env's obs_layout): warm-up with the guide's action in 80 % of the
#     slots, a behaviour-cloning pretrain of the shared actor, a BC term in every actor loss.
# A third of the recipe's budget, shorter curriculum stages, 40 evaluation episodes per map.
name: quickstart
env:
  n_agents: 3
  map_name: env1
  max_steps: 100
  guide: yield
algo:
  name: maddpg
  action_scheme: gumbel_softmax
  batch_size: 256
  learning_rate: 0.001
  learning_starts: 3000
  train_freq: 4
  gradient_steps: 1
  buffer_size: 100000
  actor_net: [128, 128]
  critic_net: [256, 256]
  kwargs:
    warmup_expert_prob: 0.8
    bc_pretrain_steps: 500
    bc_coef: 0.5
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
    - {map_name: env1, episodes: 40, range_begin: [2, 6], range_end: [4, 10]}
    - {map_name: env2, episodes: 40, range_begin: [3, 8], range_end: [4, 12]}
    - {map_name: env3, episodes: 40, range_begin: [4, 10], range_end: [4, 14]}
    - {map_name: env4, episodes: 40, range_begin: [4, 12], range_end: [4, 14]}
    - {map_name: env5, episodes: 40, range_begin: [4, 14], range_end: [4, 14]}
eval:
  maps: [env3, env4, env5]
  agents: [3, 4]
  episodes: 40
  seed: 12345
  start_target_range: [4, 14]
render:
  map_name: env4
  n_agents: 4
  seed: 12346
  out: trajectory.png
