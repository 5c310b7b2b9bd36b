# The paper's setting (Chen et al. 2024, §2-§5) in the paper's world: the particle environment's
# physics (forces, damping, soft contacts), the local A* expert in the observation and the reward
# (A* around the robots each robot sees, replanned every step), and per-robot termination (a robot
# is done for learning when it arrives, paid nothing after). 3 robots trained through the five-map
# curriculum env1 -> env5 (1000 episodes each, start-target range growing from small to
# large), gamma 0.95, tau 0.01, batch 1024, central critic of five layers (4 hidden x 512), reward weights of
# Table 2; evaluated on env1-env5 and the unseen map with 3, 4 and 6 robots, 100
# episodes per map (Tables 3-4). Long (about 4 h per seed on one core of a 2-core CPU): docs/results/PAPER_WORLD.md has the
# runs, their wall times and the paper's tables beside ours.
name: paper
env:
  n_agents: 3
  map_name: env1
  physics: mpe
  guide: local-astar
  arrival: acting
  reward: {k1: 10.0, k2: 0.2, k3: 0.2, k4: 0.4, k5: 0.8, s1: 5.0, s2: -0.2}
algo:
  name: maddpg
  action_scheme: gaussian_argmax  # Gaussian noise on the 9 outputs, argmax executed (Eq. 18)
  gamma: 0.95
  tau: 0.01
  batch_size: 1024
  learning_rate: 0.001
  buffer_size: 1000000
  # The paper does not say how often it updates; OpenAI's MADDPG code (the stack its particle
  # environment comes from) updates once every 100 env steps: 4 copies x 25 vec steps.
  train_freq: 25
  gradient_steps: 1
  critic_net: [512, 512, 512, 512]   # five linear layers (Fig. 6): 4 hidden of 512 + output
  actor_net: [256, 256]
train:
  total_timesteps: 3000000   # an upper bound: 5000 episodes x 200 steps x 3 agents; the curriculum ends it
  n_envs: 4
  num_cpus: 0
  seed: 0
  checkpoint_freq: 100000
  progress_bar: true
curriculum:
  enabled: true
  growth_steps: 10
  stop_at_end: true            # the budget is 5 x 1000 episodes
  stages:                      # ranges in cells (start-target straight-line distance)
    - {map_name: env1, episodes: 1000, range_begin: [1, 4], range_end: [2, 8]}
    - {map_name: env2, episodes: 1000, range_begin: [2, 8], range_end: [3, 10]}
    - {map_name: env3, episodes: 1000, range_begin: [3, 10], range_end: [4, 12]}
    - {map_name: env4, episodes: 1000, range_begin: [4, 12], range_end: [5, 14]}
    - {map_name: env5, episodes: 1000, range_begin: [5, 14], range_end: [6, 16]}
eval:
  maps: [env1, env2, env3, env4, env5, unknown]
  agents: [3, 4, 6]
  episodes: 100
  seed: 12345
render:
  map_name: env4
  n_agents: 4
  seed: 0
  out: trajectory.png
