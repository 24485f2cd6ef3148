defaults: [schema_maze, _self_]
