# Search space of `sb3-mapf tune`: the seven reward weights of Eq. 19 around the paper's
# Table 2 values (k1=10, k2=0.2, k3=0.2, k4=0.4, k5=0.8, S1=5, S2=-0.2).
# Each entry: low, high, optional log (log-scale sampling, needs low > 0), step, type
# (float | int) and target (config path; known names have one). See tune/README.md.
params:
  k1: {low: 1.0, high: 100.0, log: true}    # goal shaping exp(-k1 * distance): a decay rate, log scale
  k2: {low: 0.02, high: 2.0, log: true}     # collision-force decay exp(-k2 * d), log scale
  k3: {low: 0.0, high: 1.0}                 # cost of following the expert direction (0 allowed)
  k4: {low: 0.0, high: 2.0}                 # cost of leaving the expert direction (0 allowed)
  k5: {low: 0.05, high: 5.0, log: true}     # cost of stopping
  s1: {low: 0.5, high: 50.0, log: true}     # scale of the goal term
  s2: {low: -2.0, high: 0.0}                # scale of the cumulative collision count (a penalty: <= 0)
# The first trial of a new study tries the paper's weights, so the tuned config is never
# worse than the defaults on the tuning evaluation.
enqueue_defaults: true
