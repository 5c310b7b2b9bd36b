name: experiment
env:
  n_agents: 8
  map_name: random-32-32-10-s1
  max_steps: auto
  physics: rigid
  dt: null
  max_speed: null
  agent_radius: null
  goal_tolerance: null
  cell_size: null
  start_target_range: null
  success_discount: 0.95
  guide: astar
  teacher: null
  obs_extras:
  - cost_to_go
  max_accel: null
  action_delay: 0
  obs_noise: 0.0
  shield: pibt
  arrival: team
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
  policy: MlpPolicy
  learning_rate: null
  buffer_size: null
  learning_starts: null
  batch_size: null
  tau: null
  gamma: null
  train_freq: null
  gradient_steps: null
  action_scheme: null
  exploration_std: null
  actor_net:
  - 128
  - 128
  critic_net:
  - 64
  - 64
  bc_pretrain_steps: null
  bc_source: null
  device: auto
  kwargs: {}
train:
  total_timesteps: 100000
  n_envs: 4
  num_cpus: 0
  seed: 0
  checkpoint_freq: 0
  log_interval: 10
  loggers:
  - stdout
  - csv
  - tensorboard
  progress_bar: false
  verbose: 1
  torch_threads: null
curriculum:
  enabled: false
  stages: []
  growth_steps: 10
  stop_at_end: false
eval:
  enabled: true
  maps:
  - env1
  - env2
  - env3
  - env4
  - env5
  agents:
  - 3
  episodes: 100
  seed: 12345
  start_target_range: null
  deterministic: true
  scenarios: {}
render:
  enabled: true
  map_name: env1
  n_agents: 3
  seed: 0
  out: trajectory.png
benchmark:
  methods:
  - astar
  - yield
  - random
  - local-astar
  - ppo
  - dqn
  - ppo_bc
  - dqn_bc
  - ddpg
  - td3
  - maddpg
  - maddpg_argmax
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
