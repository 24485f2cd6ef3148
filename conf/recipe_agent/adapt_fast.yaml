# @package _global_
# The fast recipe's agent settings are the modular agent's.
defaults: [modular_fast]

loss:
  critic_thread: false      # its high-level loss has no separate actor and critic halves
