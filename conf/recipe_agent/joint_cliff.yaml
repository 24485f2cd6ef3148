# @package _global_
# The cliff recipe's agent settings are the modular agent's.
defaults: [modular_cliff]
