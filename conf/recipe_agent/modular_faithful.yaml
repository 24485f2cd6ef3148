# @package _global_
# The faithful recipe's part for the actor-critic agents (modular, independent, joint).
agent:
  init: unit_scaling        # TF1's uniform unit scaling x1.43, zero biases, STOP bias -3
