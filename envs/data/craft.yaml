# Crafting world rules and tasks (Andreas, Klein & Levine 2017, arXiv 1611.01796, §4.2 and appendix).
#
# Format (every name below must be one of `kinds`):
#   kinds:      the object kinds, in channel order (index = feature channel).
#   boundary:   the kind that fills the border ring.
#   workshops:  kinds at which USE crafts.
#   grabbable:  optional: the kinds that USE moves from the faced cell into the inventory;
#               by default every kind that is not the boundary, a workshop or an obstacle
#               (as in the authors' code: any item that is not part of the environment,
#               crafted items included, though generated scenarios place none).
#   recipes:    {workshop: [[output, [input, ...]], ...]} tried in this order at each USE.
#   obstacles:  {kind: {tool: kind, consumed: bool}}: USE with `tool` in the inventory
#               clears the faced cell of `kind` (consuming the tool if `consumed`).
#   guarded:    {goal kind: guard kind}: scenario step 2 (goal at (gx, 1), guard around it).
#   place:      [[kind, count], ...]: scenario steps 3-4, each object at a random empty cell.
#   symbols:    the sketch vocabulary (subpolicy names), in index order.
#   glyphs:     optional {kind: character} for text maps (defaults cover the kinds below).
#   tasks:      [{name, goal, sketch: [symbol, ...]}]: goal = the kind the inventory must hold.
kinds: [boundary, toolshed, workbench, factory, water, stone, iron, grass, wood, gold,
        gem, plank, stick, axe, rope, bed, shears, cloth, bridge, ladder]
boundary: boundary
workshops: [toolshed, workbench, factory]
recipes:
  toolshed:  [[plank, [wood]], [axe, [stick, iron]], [rope, [grass]]]
  workbench: [[stick, [wood]], [bed, [plank, grass]], [shears, [stick, iron]]]
  factory:   [[cloth, [grass]], [bridge, [iron, wood]], [ladder, [plank, stick]]]
obstacles:
  water: {tool: bridge, consumed: true}
  stone: {tool: axe, consumed: false}
guarded:
  gold: water
  gem: stone
place: [[iron, 4], [grass, 4], [wood, 4], [toolshed, 1], [workbench, 1], [factory, 1]]
symbols: [get_wood, get_grass, get_iron, use_toolshed, use_workbench, use_factory,
          use_bridge, use_axe]
tasks:
  - {name: make plank, goal: plank, sketch: [get_wood, use_toolshed]}
  - {name: make stick, goal: stick, sketch: [get_wood, use_workbench]}
  - {name: make cloth, goal: cloth, sketch: [get_grass, use_factory]}
  - {name: make rope, goal: rope, sketch: [get_grass, use_toolshed]}
  - {name: make bridge, goal: bridge, sketch: [get_iron, get_wood, use_factory]}
  - {name: make bed, goal: bed, sketch: [get_wood, use_toolshed, get_grass, use_workbench]}
  - {name: make axe, goal: axe, sketch: [get_wood, use_workbench, get_iron, use_toolshed]}
  - {name: make shears, goal: shears, sketch: [get_wood, use_workbench, get_iron, use_workbench]}
  - {name: get gold, goal: gold, sketch: [get_iron, get_wood, use_factory, use_bridge]}
  - {name: get gem, goal: gem, sketch: [get_wood, use_workbench, get_iron, use_toolshed, use_axe]}
