# @package _global_
# The fast recipe's agent settings are the modular agent's.
defaults: [modular_fast]
