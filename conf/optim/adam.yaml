name: adam
lr: 0.001
max_grad_norm: 1.0
