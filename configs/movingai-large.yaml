# The field's benchmark on a bigger map with bigger teams: random-64-64-10 (3 687 free cells) with
# K = 128, 256 and 512 agents, the centralized planners beside the yield guide.
#
#   sb3-mapf benchmark --config configs/movingai-large.yaml --results docs/results/MOVINGAI_LARGE.md
#
# The planners read compiled BFS distance tables and pibt is a compiled PIBT (1 024 agents on
# Berlin_1_256 plan in about 2 s, docs/PLANNERS.md); lacam's search is still pymapf's pure Python.
# The tracked episodes of 512 robots are what costs here, so this runs few episodes.
name: movingai-large
env:
  n_agents: 8
  map_name: random-64-64-10
  max_steps: auto
  guide: yield
eval:
  maps: [random-64-64-10]
  agents: [128, 256, 512]
  episodes: 5
  seed: 30000
  start_target_range: null
render:
  enabled: false
benchmark:
  report: field
  methods: [yield, pibt, lacam]
  seeds: [0]
