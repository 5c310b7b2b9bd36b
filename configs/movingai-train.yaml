# Training of the shipped model `pretrained:movingai` (sb3_mapf/models, docs/PRETRAINED.md): the
# yield-guided recipe of configs/recipe.yaml scaled to the field's setting of configs/movingai.yaml,
# teams of 8 on 32 x 32 maps.
#
#   sb3-mapf train --config configs/movingai-train.yaml --run-dir runs/movingai-train
#   python -m sb3_mapf.models ship runs/movingai-train movingai   # the inference copy, registry entry
#
# Only generated maps, seeds 1-3 of each family (sb3_mapf.envs.maps.MAP_FAMILIES): never the
# evaluation maps of configs/movingai.yaml (the shipped random-32-32-10 / -20 / empty-32-32 files,
# room-32-32-8-s0, maze-32-32-2-s0) nor its scenarios. The curriculum walks the families with the
# start-target range growing from short hops to most of the map.
#
# What keeps the file small: actor [128, 128]; the k-nearest central critic (KNearestPolicy, each
# agent's critic sees itself and its 4 nearest agents within 8 cells, docs/CRITIC.md) with [64, 64],
# whose input does not grow with the team; the shipped copy drops the optimizer state and stores
# the target networks once (sb3_mapf.models.shipping).
name: movingai-train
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
  buffer_size: 100000
  actor_net: [128, 128]
  critic_net: [64, 64]
  kwargs:
    warmup_expert_prob: 0.8
    bc_pretrain_steps: 500
    bc_coef: 0.5
    policy_kwargs: {critic_k: 4, critic_radius: 0.25}
train:
  total_timesteps: 600000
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
  stop_at_end: true   # 6 x 40 episodes; total_timesteps is only the upper bound
  stages:
    - {map_name: random-32-32-10-s1, episodes: 40, range_begin: [2, 8], range_end: [4, 16]}
    - {map_name: room-32-32-8-s1, episodes: 40, range_begin: [4, 16], range_end: [4, 24]}
    - {map_name: maze-32-32-2-s1, episodes: 40, range_begin: [4, 16], range_end: [4, 24]}
    - {map_name: warehouse-32-32-4-s1, episodes: 40, range_begin: [4, 16], range_end: [4, 24]}
    - {map_name: random-32-32-10-s2, episodes: 40, range_begin: [4, 24], range_end: [4, 40]}
    - {map_name: random-32-32-20-s3, episodes: 40, range_begin: [4, 40], range_end: [4, 40]}
# not run after training (eval.enabled false); the defaults of `sb3-mapf evaluate pretrained:movingai`:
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
