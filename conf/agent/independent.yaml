# The Independent baseline (paper §4.3 (c)): a policy per task, the modular agent's options.
defaults: [schema_independent, _self_]
