# @package _global_
# Improved recipe (beyond the paper): PPO-style clipped minibatch updates with GAE (lambda
# 0.95) and standardized advantages, Adam, many worlds stepped together and large batches,
# and a stronger task critic: an MLP (64-64 tanh) with one value per (task, sketch position).
# Same subpolicies, curriculum and data as the paper's. Search notes: docs/experiments.md.
# The agent's part of the recipe: conf/recipe_agent/<agent>_fast.yaml.
defaults:
  - override /loss: ppo
  - override /optim: adam

env:
  n_envs: 1024
loss:
  epochs: 1
collector:
  frames_per_batch: 16384   # 16 steps of each of the 1024 worlds per update
  max_minutes: 30           # `make train` is bounded; override with collector.max_minutes=null
eval:
  every: 50
threads: 1                  # one torch thread: faster than two on two cores (docs/experiments.md)

recipe: fast
