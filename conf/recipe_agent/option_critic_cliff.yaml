# @package _global_
# The cliff recipe's part for the option-critic: the modular agent's policy network and
# torque noise floor (its options have no STOP head and its critic is the option values).
agent:
  hidden: [64, 64]          # intra-option policy MLP (tanh) and option-value MLP width
  min_std: 0.2              # floor under the torque noise
  clip: true                # PPOC: the recipe's 10 epochs per batch, clipped as PPO's
