# Modular agent: one MLP per sketch symbol, task-conditioned critics (paper §3).
name: modular
hidden: 128
stop_bias: -3.0
first_layer: dense     # dense | sparse (same function, computed from the non-zero features)
critic: task+state     # task+state | state | task | none
sparse_critic: false  # the critic from the non-zero features (cheaper only on very sparse inputs)
