# Adaptation (paper §4.5): a high-level policy over a trained modular run's subpolicies, for
# tasks without a sketch: agent.source=<checkpoint.pt> env.tasks=[...] (crafting, maze).
# Options and defaults: AdaptAgentConfig in torchrl_sketch/trainer/config.py.
defaults: [schema_adapt, _self_]
