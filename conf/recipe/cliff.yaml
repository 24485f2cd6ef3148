# @package _global_
# Cliff world (SPEC §5) with continuous subpolicies (torchrl_sketch/continuous.py): per symbol
# a clipped Normal over the 8 ant torques (learned state-independent std) and a STOP head,
# an MLP task critic, observations standardized by running statistics; PPO with
# GAE (gamma 0.99, lambda 0.95), standardized advantages and Adam: the usual MuJoCo recipe.
# `python -m torchrl_sketch.train env=cliff agent=modular recipe=cliff`.
defaults:
  - override /env: cliff
  - override /loss: ppo
  - override /optim: adam

env:
  n_envs: 32
  # Reward weights for learning (the world's defaults: 0.1 per tile, +1 goal, -1 fall).
  # Measured on the 4 single-segment paths (completion ~0.2 in each case, 0.4-1.7M steps):
  # - 1 per tile, no fall penalty: the ant learns to thrash in any direction (falls end 72% of
  #   episodes; the successes are lunges onto 1-tile paths);
  # - a fall penalty (0.5 or 1): a STOP on the last symbol ends the episode at 0, safer than
  #   walking on, and PPO learns to quit (71-74% of episodes end by STOP);
  # - 5 per tile: the subpolicies do learn their direction (north moves +y, ...).
  # Hence a dominant progress reward and no explicit fall penalty: a fall still ends the
  # episode and forfeits the progress and the goal bonus still to come.
  progress_reward: 5.0      # per tile of progress
  fall_penalty: 0.0
  # An ant tipped on its side or back does not get up again: ending its episode there
  # (as a fall) instead of idling to the time limit gave 0.33 on the single-segment paths
  # after 1.62M env steps / 37.9k episodes (20 min, 1 thread), against 0.25 after 1.87M /
  # 20.4k episodes without it. An alive bonus (0.05 per step, goal bonus 10) on top made the
  # ant idle instead: 0.17 after 1.09M steps.
  upright_min: 0.0
  # Also measured (single-segment paths, 1 thread each, two runs side by side): a fall
  # penalty of 5 with quitting charged as a fall: 0.25 at 1.6M steps (slower ants, still 80%
  # falls); env.fall_forfeits_progress=true (a fall takes back the episode's progress reward):
  # 0.11-0.24 from scratch at 1.6M steps, tipping still ends 41-70% of the episodes; a
  # control cost of 0.005 (with fall_penalty 1 and quit_is_failure): 0.35 after 4.08M.
  # upright_min 0.5 (tilts past 60 degrees end the episode): 0.33 after 1.81M steps (22 min);
  # with fall_forfeits_progress and quit_is_failure as well: 0.14 after 1.64M.
agent:
  hidden: [64, 64]          # subpolicy MLP (tanh)
  activation: tanh
  stop_bias: -7.0           # subtasks of up to 500 steps: p(STOP) ~ 1e-3 per step at init;
                            # the paper's -3 (p ~ 0.05, for 15-step subtasks) gave 12-step
                            # episodes and completion 0.03 after 140k steps here
  log_std_init: -0.5
  min_std: 0.0              # floor under the torque noise; without one the noise collapses
                            # (sigma 0.6 -> 0.1 by 1.2M steps). 0.2 gave 0.35 after 3.86M steps,
                            # as without; loss.entropy_coef=0.01 instead makes sigma explode
                            # (the bonus is the unclipped Gaussian's entropy): 0.24-0.34
  obs_norm: true
  critic_hidden: [64, 64]   # MLP critic with one output per task (null: the paper's linear critic)
  critic_per_step: true     # ... and per sketch position (the value of a state depends on the
                            # segments still to walk)
loss:
  gamma: 0.99
  lmbda: 0.95
  entropy_coef: 0.0
  critic_coef: 0.5
  clip_epsilon: 0.2
  normalize_advantage: true
  epochs: 10
  minibatches: 8
optim:
  lr: 3.0e-4
  max_grad_norm: 0.5
collector:
  frames_per_batch: 2048    # 64 steps of each of the 32 ants per update
  max_episodes: null
eval:
  every: 50
  episodes_per_task: 16
  n_envs: 32
