# The Joint baseline (paper §4.3 (d)): one policy over the features and the sketch's encoding.
# Its options are the modular agent's (ModularAgentConfig); the search that kept the defaults
# (128 hidden units): docs/experiments.md, "The baselines".
defaults: [schema_joint, _self_]
