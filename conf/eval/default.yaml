every: 100               # updates between evaluations (0: none)
episodes_per_task: 100
n_envs: 1000
target_completion: null  # stop once mean completion reaches this
mode: sample             # sample: draw the actions (the paper); mean: each distribution's mode
