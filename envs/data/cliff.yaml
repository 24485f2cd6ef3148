# Cliff world paths (Andreas, Klein & Levine 2017, arXiv 1611.01796, appendix, "Cliff environment").
#
# Format:
#   tile_size:       side of one square tile, in metres (the path is one tile wide).
#   segment_length:  [min, max] tiles in one straight segment, drawn uniformly for every segment
#                    at every reset (so every task has variable-length paths).
#   directions:      the sketch vocabulary, in symbol-index order: symbol -> unit step [dx, dy]
#                    on the tile grid (x points east, y points north).
#   tasks:           [{name, sketch: [direction, ...]}]: the path starts at the start tile and
#                    runs one straight segment per sketch symbol; its last tile is the goal.
#                    A sketch whose path can overlap itself for some segment lengths is an error.
tile_size: 3.0
segment_length: [1, 3]
directions:
  north: [0, 1]
  east: [1, 0]
  south: [0, -1]
  west: [-1, 0]
tasks:
  - {name: path 0, sketch: [north]}
  - {name: path 1, sketch: [east]}
  - {name: path 2, sketch: [south]}
  - {name: path 3, sketch: [west]}
  - {name: path 4, sketch: [west, south]}
  - {name: path 5, sketch: [west, north, north]}
  - {name: path 6, sketch: [north, east, north]}
  - {name: path 7, sketch: [west, north]}
  - {name: path 8, sketch: [east, south]}
  - {name: path 9, sketch: [north, west, west]}
  - {name: path 10, sketch: [east, north, east]}
  - {name: path 11, sketch: [south, east]}
  - {name: path 12, sketch: [south, west]}
  - {name: path 13, sketch: [south, south]}
  - {name: path 14, sketch: [south, south, west]}
  - {name: path 15, sketch: [east, south, south]}
  - {name: path 16, sketch: [east, east]}
  - {name: path 17, sketch: [east, north]}
  - {name: path 18, sketch: [north, east]}
  - {name: path 19, sketch: [west, west]}
  - {name: path 20, sketch: [north, north]}
  - {name: path 21, sketch: [north, west]}
  - {name: path 22, sketch: [west, west, south]}
  - {name: path 23, sketch: [south, east, south]}
