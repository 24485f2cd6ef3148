# The option-critic baseline (paper §4.3 (a)). The paper trains it with every task active
# from the start (length-weighted sampling only): add curriculum=no_length.
# Options and defaults: OptionCriticAgentConfig in torchrl_sketch/trainer/config.py; the
# search that kept them (xi = 0.01): docs/experiments.md, "The baselines".
defaults: [schema_option_critic, _self_]
