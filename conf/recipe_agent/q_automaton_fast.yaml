# @package _global_
# The fast recipe's part for the Q automaton (its loss settings are not used: Q-learning from
# the replay buffer with the discount loss.gamma). Search notes: docs/experiments.md.
optim:
  lr: 3.0e-4                # Adam; 1e-3 learnt less per env step (2M-step search runs)
