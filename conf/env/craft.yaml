# Crafting world (SPEC §3) behind the sketch layer (SPEC §2).
name: craft
n_envs: 100            # worlds stepped together
rules: null            # rules/tasks YAML file; null = the packaged SPEC tables
tasks: null            # subset of task names to train on; null = all
max_steps: 100
max_subtask_steps: 15
reward_on: goal        # goal | sketch_end
obs_dtype: uint8       # storage of the 0/1/count features: uint8 (a quarter of float32's bytes, same values) | float32
backend: auto          # auto (compiled CPU kernels where numba runs, else tensor code) | torch | numba
