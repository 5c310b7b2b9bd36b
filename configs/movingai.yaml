# The field's benchmark: MovingAI maps and scenarios (Stern et al. 2019), teams of K = 8 ... 128, the
# success rate of every method against K per map (docs/results/MOVINGAI.md has the run and how to read it).
#
#   sb3-mapf benchmark --config configs/movingai.yaml --out-dir runs/movingai --results docs/results/MOVINGAI.md
#
# Methods: the blind A* expert and the yield guide (local rules), ORCA (the robotics baseline: each
# robot on its shortest path with reciprocal collision avoidance), the centralized planners PIBT and
# LaCAM, which know the whole map and team (the ceiling), and CS-PIBT with greedy preferences (each
# robot's A* move first, PIBT among neighbours within 2 cells through the pibt shield: the baseline a
# learned ranking must beat). Two shipped learned models, loaded and evaluated as they are (not trained
# here), each with the guide, observation channels and shield of its own training config: the
# local-only actor pretrained:movingai (no messages) and pretrained:movingai-pibt, whose 9 scores rank
# the moves behind the pibt shield. On random-32-32-10, the first episodes of each K are the blocks of
# the genuine scenario file random-1; everything else is seeded random instances with starts and
# targets anywhere on the map. The rooms and maze maps are generated (never the training maps of a
# learned method: pick other seeds there).
name: movingai
env:
  n_agents: 8
  map_name: random-32-32-10
  max_steps: auto      # the limit follows the episode's longest shortest path (sb3_mapf.envs.mapf_v0)
eval:
  maps: [random-32-32-10, random-32-32-20, empty-32-32, room-32-32-8-s0, maze-32-32-2-s0]
  scenarios: {random-32-32-10: random-32-32-10-random-1}
  agents: [8, 16, 32, 64, 128]
  episodes: 100
  seed: 20000
  start_target_range: null
render:
  enabled: false
benchmark:
  report: field
  methods: [astar, yield, orca, pibt, lacam, cs-pibt, "pretrained:movingai", "pretrained:movingai-pibt"]
  seeds: [0]
