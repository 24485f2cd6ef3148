# Modular agent: one MLP per sketch symbol, task-conditioned critics (paper §3).
name: modular
hidden: 128
stop_bias: -3.0
first_layer: auto      # dense | sparse (same function, from the non-zero features) | auto: sparse for > 64 features
critic: task+state     # task+state | state | task | none
sparse_critic: auto   # the critic from the non-zero features: true | false | auto (with the sparse first layer)
critic_per_step: false # one critic per (task, sketch position), beyond the paper (the maze's features do not show the position)
critic_hidden: null     # a list (e.g. [64, 64]): an MLP task critic instead of the paper's linear one
