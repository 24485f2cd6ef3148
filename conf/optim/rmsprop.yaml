name: rmsprop
lr: 0.001
alpha: 0.99
max_grad_norm: 1.0
