# @package _global_
# Improved recipe (beyond the paper): PPO-style clipped minibatch updates with GAE (lambda
# 0.95) and standardized advantages, Adam, many worlds stepped together and large batches,
# and a stronger task critic: an MLP (64-64 tanh) with one value per (task, sketch position).
# Same subpolicies, curriculum and data as the paper's.
# Measured (10-min maze runs, threads=1): the paper's linear critic 0.85; one per sketch
# position 0.87 (the maze's 12 sensors do not show the position); the MLP per position 0.93.
# One epoch of 4 minibatches per batch: crafting, 20-min runs side by side on one thread each,
# 1 epoch 0.92 (38k env steps/s), 2 epochs x 2 minibatches 0.92 (29k), 4 x 4 0.93 at 21.5 min
# (17k): the same completion per minute at twice the env steps per second.
defaults:
  - override /loss: ppo
  - override /optim: adam

agent:
  critic_per_step: true     # one value function per (task, sketch position)
  critic_hidden: [64, 64]   # MLP critic (sparse first layer on the crafting features)
env:
  n_envs: 1024
loss:
  epochs: 1
  minibatches: 4
collector:
  frames_per_batch: 16384   # 16 steps of each of the 1024 worlds per update
  max_minutes: 30           # `make train` is bounded; override with collector.max_minutes=null
eval:
  every: 50
