# @package _global_
# The paper's recipe as published (no overrides).

recipe: faithful
