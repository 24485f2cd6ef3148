# PPO-style clipped multi-epoch updates on the same loss (forced STOPs masked).
defaults: [schema, _self_]
name: ppo
lmbda: 0.95
critic_coef: 0.5
clip_epsilon: 0.2
normalize_advantage: true
epochs: 4
minibatches: 4
