# @package _global_
# The paper's hyperparameters (the schema's defaults: 100 worlds, 2,000 transitions per
# update, RMSProp lr 1e-3, gamma 0.9, the linear task critic) on 20-step slices of running
# worlds, the returns bootstrapped from the critic at each slice's end (GAE with lambda 1):
# this project's first recipe, kept for comparison with `faithful`.

recipe: slices
