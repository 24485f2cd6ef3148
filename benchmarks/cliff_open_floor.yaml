# A learner check for the cliff world (not a task of the paper): one path, east, of a single
# 20 m tile, so the goal edge lies 10 m east of the start and the edges to the sides 10 m away.
# The ant barely meets the cliff; what remains is Gymnasium's Ant problem: learn to walk east.
#   python benchmarks/cliff_multitask.py --tasks all env.rules=benchmarks/cliff_open_floor.yaml \
#       env.reward.progress=400 ...   (20 per metre, as recipe=cliff pays on its 3 m tiles)
# (docs/experiments.md has the command and what it measured).
tile_size: 20.0
segment_length: [1, 1]
directions:
  north: [0, 1]
  east: [1, 0]
  south: [0, -1]
  west: [-1, 0]
tasks:
  - {name: east, sketch: [east]}
