# PPO-style clipped multi-epoch updates on the same loss (masking forced STOPs).
name: ppo
gamma: 0.9
lmbda: 0.95
entropy_coef: 0.001
critic_coef: 0.5
clip_epsilon: 0.2
normalize_advantage: true
epochs: 4
minibatches: 4
