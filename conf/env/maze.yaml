# Maze world, the "light world" (SPEC §4), behind the sketch layer (SPEC §2).
name: maze
n_envs: 100            # worlds stepped together
rules: null            # routes/tasks YAML file; null = the packaged SPEC tasks (envs/data/maze.yaml)
tasks: null            # subset of task names (routes) to train on; null = all
max_steps: 100
max_subtask_steps: 15
reward_on: goal        # goal | sketch_end
obs_dtype: float32     # float32 | float64 | float16 | bfloat16 (the sensors are fractional)
