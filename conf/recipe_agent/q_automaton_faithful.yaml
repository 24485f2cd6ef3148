# @package _global_
# The faithful recipe's whole-episode collection feeds the sketch actor-critic loss (the
# Monte Carlo return of paper eq. 2-3); this agent trains its own loss on running worlds.
# Its optimizer is its own too: Adam (the authors' Q model's) at the fast recipe's searched
# rate, not the actor-critic's TF RMSProp at 1e-3. Search notes: docs/experiments.md.
collector:
  mode: steps
loss:
  estimator: gae
optim:
  name: adam
  lr: 3.0e-4
