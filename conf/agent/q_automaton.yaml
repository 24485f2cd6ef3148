# The Q automaton (paper §4.3 (b)): discrete worlds only (craft, maze); on the cliff world
# the trainer refuses it, naming the worlds it is defined for. Options and defaults:
# QAutomatonAgentConfig in torchrl_sketch/trainer/config.py; the search that chose the fast
# recipe's learning rate (conf/recipe_agent/q_automaton_fast.yaml): docs/experiments.md.
defaults: [schema_q_automaton, _self_]
