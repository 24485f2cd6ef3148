# @package _global_
# Improved recipe (beyond the paper): PPO-style clipped multi-epoch updates with GAE (lambda
# 0.95) and standardized advantages, Adam, many worlds stepped together, large batches and the sparse first layer (the
# 1024 features are mostly zeros). Same agent, critic, curriculum and data as the paper's.
defaults:
  - override /loss: ppo
  - override /optim: adam

env:
  n_envs: 512
  obs_dtype: uint8          # the same 0/1/count features in a quarter of the bytes
collector:
  frames_per_batch: 16384   # 32 steps of each of the 512 worlds per update
agent:
  first_layer: sparse
eval:
  every: 20
