name: adam
lr: 0.001
max_grad_norm: 1.0
lr_final: null        # with anneal_frames: lr decays linearly to lr_final over that many env steps
anneal_frames: null
