# @package _global_
# The cliff recipe's part for the actor-critic agents (modular, independent, joint).
agent:
  hidden: [64, 64]          # subpolicy MLP (tanh)
  stop_bias: -7.0           # p(STOP) ~ 1e-3 per step at init: 0.13 over a 150-step subtask
  min_std: 0.2              # floor under the torque noise
  critic_hidden: [64, 64]   # MLP critic with one output per task ...
  critic_per_step: true     # ... and per sketch position
