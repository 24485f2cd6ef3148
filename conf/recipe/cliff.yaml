# @package _global_
# Cliff world (SPEC §5) with continuous subpolicies (torchrl_sketch/continuous.py): per symbol
# a clipped Normal over the 8 ant torques (learned state-independent std) and a STOP head
# (bias -3), an MLP task critic, observations standardized by running statistics; PPO with
# GAE (gamma 0.99, lambda 0.95), standardized advantages and Adam: the usual MuJoCo recipe.
# `python -m torchrl_sketch.train env=cliff agent=modular recipe=cliff`.
defaults:
  - override /env: cliff
  - override /loss: ppo
  - override /optim: adam

env:
  n_envs: 32
agent:
  hidden: [64, 64]          # subpolicy MLP (tanh)
  activation: tanh
  log_std_init: -0.5
  obs_norm: true
  critic_hidden: [64, 64]   # MLP critic with one output per task (null: the paper's linear critic)
loss:
  gamma: 0.99
  lmbda: 0.95
  entropy_coef: 0.0
  critic_coef: 0.5
  clip_epsilon: 0.2
  normalize_advantage: true
  epochs: 10
  minibatches: 8
optim:
  lr: 3.0e-4
  max_grad_norm: 0.5
collector:
  frames_per_batch: 2048    # 64 steps of each of the 32 ants per update
  max_episodes: null
eval:
  every: 10
  episodes_per_task: 16
  n_envs: 32
