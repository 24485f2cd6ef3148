# @package _global_
# The faithful recipe's agent settings are the modular agent's.
defaults: [modular_faithful]
