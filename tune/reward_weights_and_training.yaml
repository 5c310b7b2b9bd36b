# The reward weights plus three training hyperparameters (Table 2 values in comments).
params:
  k1: {low: 1.0, high: 100.0, log: true}
  k2: {low: 0.02, high: 2.0, log: true}
  k3: {low: 0.0, high: 1.0}
  k4: {low: 0.0, high: 2.0}
  k5: {low: 0.05, high: 5.0, log: true}
  s1: {low: 0.5, high: 50.0, log: true}
  s2: {low: -2.0, high: 0.0}
  learning_rate: {low: 1.0e-4, high: 3.0e-3, log: true}
  tau: {low: 0.002, high: 0.05, log: true}              # paper: 0.01
  exploration_std: {low: 0.05, high: 0.5, log: true}   # Gaussian exploration noise
enqueue_defaults: true
