# Maze world ("light world") rules and tasks (Andreas, Klein & Levine 2017, arXiv 1611.01796, §4.2 and
# the appendix table of maze sketches).
#
# Coordinates: x grows to the right, y grows upward (as in the text maps, first line on top).
# Rooms are 6x6 cells sharing their walls; a route is a string of room moves:
#   L (x - 1), R (x + 1), U (y + 1), D (y - 1), starting in the start room.
#
# Format:
#   symbols:    the sketch vocabulary (subpolicy names), in index order.
#   moves:      {letter: symbol}: the symbol of each route letter (all four letters needed).
#   p_locked:   probability that a door is locked; its key then lies in the room before it.
#   widen:      the board is the bounding box of the route's rooms widened by 0..widen rooms
#               on each side, each side drawn independently.
#   key_offset: [lo, hi]: a key lies at its room's centre plus an offset in lo..hi on each
#               axis (-2 <= lo <= hi <= 2 keeps it inside the room).
#   tasks:      the task table, in task-index order. Each entry is a route string (the task
#               is named after its route) or {name, route, sketch}; a route never revisits a
#               room, and its sketch defaults to the symbols of its letters.
symbols: [left, right, up, down]
moves: {L: left, R: right, U: up, D: down}
p_locked: 0.5
widen: 1
key_offset: [-1, 2]
tasks:  # the paper's rooms 1-10, in order
  - LL
  - LD
  - RD
  - UL
  - UR
  - URU
  - DRU
  - LLD
  - RDD
  - LUR
