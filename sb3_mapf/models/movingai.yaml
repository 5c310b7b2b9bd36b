name: movingai-train
env:
  n_agents: 8
  map_name: random-32-32-10-s1
  max_steps: auto
  dt: null
  max_speed: null
  agent_radius: null
  goal_tolerance: null
  cell_size: null
  start_target_range: null
  success_discount: 0.95
  guide: yield
  teacher: null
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
  policy: KNearestPolicy
  learning_rate: 0.001
  buffer_size: 100000
  learning_starts: 6000
  batch_size: 256
  tau: null
  gamma: null
  train_freq: 4
  gradient_steps: 1
  action_scheme: gumbel_softmax
  exploration_std: null
  actor_net:
  - 128
  - 128
  critic_net:
  - 64
  - 64
  device: auto
  kwargs:
    warmup_expert_prob: 0.8
    bc_pretrain_steps: 500
    bc_coef: 0.5
    policy_kwargs:
      critic_k: 4
      critic_radius: 0.25
train:
  total_timesteps: 600000
  n_envs: 4
  num_cpus: 0
  seed: 0
  checkpoint_freq: 0
  log_interval: 10
  loggers:
  - csv
  progress_bar: false
  verbose: 0
  torch_threads: 1
curriculum:
  enabled: true
  stages:
  - map_name: random-32-32-10-s1
    episodes: 40
    range_begin:
    - 2.0
    - 8.0
    range_end:
    - 4.0
    - 16.0
  - map_name: room-32-32-8-s1
    episodes: 40
    range_begin:
    - 4.0
    - 16.0
    range_end:
    - 4.0
    - 24.0
  - map_name: maze-32-32-2-s1
    episodes: 40
    range_begin:
    - 4.0
    - 16.0
    range_end:
    - 4.0
    - 24.0
  - map_name: warehouse-32-32-4-s1
    episodes: 40
    range_begin:
    - 4.0
    - 16.0
    range_end:
    - 4.0
    - 24.0
  - map_name: random-32-32-10-s2
    episodes: 40
    range_begin:
    - 4.0
    - 24.0
    range_end:
    - 4.0
    - 40.0
  - map_name: random-32-32-20-s3
    episodes: 40
    range_begin:
    - 4.0
    - 40.0
    range_end:
    - 4.0
    - 40.0
  growth_steps: 5
  stop_at_end: true
eval:
  enabled: false
  maps:
  - random-32-32-10
  agents:
  - 8
  - 16
  - 32
  episodes: 30
  seed: 20000
  start_target_range: null
  deterministic: true
  scenarios:
    random-32-32-10: random-32-32-10-random-1
render:
  enabled: false
  map_name: env1
  n_agents: 3
  seed: 0
  out: trajectory.png
benchmark:
  methods:
  - astar
  - yield
  - random
  - ppo
  - dqn
  - ddpg
  - td3
  - maddpg
  - maddpg_gumbel
  - matd3
  - pibt
  - lacam
  - orca
  seeds:
  - 0
  - 1
  - 2
  report: paper
  method_kwargs: {}
