# The recipe that meets the learning targets on 2 CPU cores in a few minutes (docs/journal/2026-12-13-yield-guide-recipe.md has
# the measurements): 3 robots trained through env1 -> env5, evaluated with 3, 4 and 6 on env1-env5
# + unknown.
#
# Two things make it work at this budget:
#   * env.guide: yield -- the expert one-hot that mapf_v0 puts in every observation (OBS_LAYOUT.expert)
#     is the A* move made safe against the agents in view (sb3_mapf.envs.world.World.yield_actions),
#     a decentralized rule under which agents never collide. With the paper's blind A* move
#     (--set env.guide=astar) the same recipe reaches the blind expert's 60-86 % and no more.
#   * the guide used env-agnostically through the observation's expert slice (read from the env's obs_layout):
#       - warm-up with the guide's action in 80 % of the slots (20 % uniform random),
#       - a behaviour-cloning pretrain of the shared actor before the first RL update,
#       - a TD3+BC-style cross-entropy term in every actor loss, scaled by mean |Q|, so that the
#         critic can move the actor away from the guide only where that pays.
# Small networks, batch 256, one update per 4 vec steps and one torch thread keep an update cheap.
# `sb3-mapf benchmark --config configs/recipe.yaml` compares every method in this setting.
name: recipe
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
  learning_starts: 6000
  train_freq: 4
  gradient_steps: 1
  buffer_size: 200000
  actor_net: [128, 128]
  critic_net: [256, 256]
  kwargs:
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
  maps: [env1, env2, env3, env4, env5, unknown]
  agents: [3, 4, 6]
  episodes: 100
  seed: 12345
  start_target_range: [4, 14]
render:
  enabled: false
benchmark:
  # maddpg_gumbel is this recipe's learner (algo above); maddpg_argmax the same with the paper's scheme
  methods: [astar, yield, random, ppo, dqn, ddpg, td3, maddpg_argmax, maddpg_gumbel, matd3]
  seeds: [0, 1]
  # per learned method, over its defaults in sb3_mapf.methods.METHODS; the independent critics and MATD3
  # ran with the paper's scheme in docs/results/RESULTS.md
  method_kwargs:
    ppo: {learning_rate: 0.0003}
    dqn: {learning_rate: 0.0005, target_update_interval: 2000}
    ddpg: {action_scheme: gaussian_argmax}
    td3: {action_scheme: gaussian_argmax}
    matd3: {action_scheme: gaussian_argmax}
