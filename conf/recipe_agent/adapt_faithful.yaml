# @package _global_
# The faithful recipe's whole-episode collection feeds the sketch actor-critic loss (the
# Monte Carlo return of paper eq. 2-3); this agent trains its own loss on running worlds.
collector:
  mode: steps
loss:
  estimator: gae
