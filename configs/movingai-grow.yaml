# configs/movingai-train.yaml with a growing team: 8 -> 16 -> 32 agents per env copy, two map
# families per team size (docs/TRAINING.md, "Growing teams").
#
#   sb3-mapf train --config configs/movingai-grow.yaml --run-dir runs/movingai-grow
#
# Same maps, ranges, guide and networks as movingai-train.yaml; only generated maps, never the
# evaluation maps or scenarios of configs/movingai.yaml. What differs:
#   * curriculum.stages[].n_agents: each team change ends learn() at the stage boundary and training
#     goes on with a vec env of the new team and an empty replay buffer (the k-nearest critic's
#     weights fit any N; the paper's full-stack MlpPolicy is refused when this file loads);
#   * algo.buffer_size counts joint transitions, whose size grows with the team: 30 000 of them are
#     about 0.1 GB at 8 agents and 0.42 GB at 32 (13.9 kB per 32-agent joint transition);
#   * train.total_timesteps counts agent-steps over all stages (a 32-agent vec step adds 4 x 32), and
#     is only the upper bound: the curriculum's episodes end the run (stop_at_end).
name: movingai-grow
env:
  n_agents: 8
  map_name: random-32-32-10-s1
  max_steps: auto
  guide: yield
algo:
  name: maddpg
  policy: KNearestPolicy
  action_scheme: gumbel_softmax
  batch_size: 256
  learning_rate: 0.001
  learning_starts: 6000
  train_freq: 4
  gradient_steps: 1
  buffer_size: 30000
  actor_net: [128, 128]
  critic_net: [64, 64]
  kwargs:
    warmup_expert_prob: 0.8
    bc_pretrain_steps: 500
    bc_coef: 0.5
    policy_kwargs: {critic_k: 4, critic_radius: 0.25}
train:
  total_timesteps: 3000000
  n_envs: 4
  num_cpus: 0
  seed: 0
  checkpoint_freq: 0
  progress_bar: false
  verbose: 0
  torch_threads: 1
  loggers: [csv]
curriculum:
  enabled: true
  growth_steps: 5
  stop_at_end: true   # 6 x 40 episodes (of 4 env copies each); total_timesteps is the upper bound
  stages:
    - {map_name: random-32-32-10-s1, episodes: 40, range_begin: [2, 8], range_end: [4, 16]}
    - {map_name: room-32-32-8-s1, episodes: 40, range_begin: [4, 16], range_end: [4, 24]}
    - {map_name: maze-32-32-2-s1, episodes: 40, range_begin: [4, 16], range_end: [4, 24], n_agents: 16}
    - {map_name: warehouse-32-32-4-s1, episodes: 40, range_begin: [4, 16], range_end: [4, 24], n_agents: 16}
    - {map_name: random-32-32-10-s2, episodes: 40, range_begin: [4, 24], range_end: [4, 40], n_agents: 32}
    - {map_name: random-32-32-20-s3, episodes: 40, range_begin: [4, 40], range_end: [4, 40], n_agents: 32}
# not run after training (eval.enabled false); `sb3-mapf evaluate runs/movingai-grow` reads it from the run:
# the first K agents of the benchmark scenario, then seeded random instances, as configs/movingai.yaml
eval:
  enabled: false
  maps: [random-32-32-10]
  scenarios: {random-32-32-10: random-32-32-10-random-1}
  agents: [8, 16, 32]
  episodes: 30
  seed: 20000
render:
  enabled: false
