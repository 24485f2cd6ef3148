# @package _global_
# The faithful recipe's whole-episode collection feeds the sketch actor-critic loss (the
# Monte Carlo return of paper eq. 2-3); this agent trains its own loss on running worlds.
# Its options never STOP, so the sketch's end never comes: the task's reward at the goal.
env:
  reward_on: goal
collector:
  mode: steps
loss:
  estimator: gae
