# @package _global_
# Improved recipe (beyond the paper): PPO-style clipped multi-epoch updates with GAE (lambda
# 0.95) and standardized advantages, Adam, many worlds stepped together and large batches.
# Same agent, critic, curriculum and data as the paper's.
defaults:
  - override /loss: ppo
  - override /optim: adam

env:
  n_envs: 1024
collector:
  frames_per_batch: 16384   # 16 steps of each of the 1024 worlds per update
  max_minutes: 30           # `make train` is bounded; override with collector.max_minutes=null
eval:
  every: 20
