# @package _global_
# The fast recipe's part for the actor-critic agents (modular, independent, joint).
agent:
  critic_per_step: true     # one value function per (task, sketch position)
  critic_hidden: [64, 64]   # MLP critic (sparse first layer on the crafting features)
loss:
  critic_thread: true       # the critic's half of each loss in a second thread: same gradients
