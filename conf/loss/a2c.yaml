# Paper eq. 2-3: policy gradient with the discounted return (GAE, lambda = 1).
name: a2c
gamma: 0.9
lmbda: 1.0
entropy_coef: 0.001
critic_coef: 1.0
clip_epsilon: null
normalize_advantage: false
epochs: 1
minibatches: 1
