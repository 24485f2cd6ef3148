# @package _global_
# The paper's recipe as the authors' released code runs it (jacobandreas/psketch): whole
# episodes, 100 worlds in lockstep, until 2,000 transitions (the first 2,000 trained on, the
# rest discarded); a world whose episode ended stands until the round ends; each transition's
# Monte Carlo discounted return (gamma 0.9, no bootstrap); the reward at the sketch's end;
# TF1's RMSProp (lr 1e-3, decay 0.9, epsilon 1e-10 inside the root, accumulator from 1) on
# the gradient scaled by min(1, 1/|g|^2); TF1's uniform unit scaling initialisation; the
# curriculum recomputed every 500 updates over their episodes; 3M episodes. What still
# differs from that code, and why: docs/experiments.md.
# The agent's part: conf/recipe_agent/<agent>_faithful.yaml.
env:
  n_envs: 100               # one episode per world per round
  reward_on: sketch_end     # 1 when the final STOP finds the goal satisfied
collector:
  mode: episodes
  frames_per_batch: 2000
  reset_finished: false     # a finished world stands until the round ends, as theirs does
  max_episodes: 3000000
loss:
  estimator: mc
optim:
  name: tf_rmsprop
  alpha: 0.9
  rescale: squared_norm
curriculum:
  period: 500

recipe: faithful
