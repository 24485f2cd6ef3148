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
  # Gymnasium Ant-v5's reward, on the path: 20 per metre of progress (Ant-v5's forward reward,
  # 1 per m/s in each 0.05 s step), its healthy reward (1 per step) and control cost
  # (0.5 |a|^2); the episode ends when the ant tips over (upright_min 0) or falls off. Reaching
  # the goal ends the episode as well, and with it the alive bonus still to come, so the goal
  # pays that stream: alive_bonus / (1 - gamma) = 100. With a goal bonus of 10 the ants learn
  # to walk but not to arrive: 0.23-0.32 at 1.6-2.3M steps on the single-segment paths, where
  # 100 gave 0.47-0.61 from 1.8M steps on, and 0.58 after 4.92M steps in 52 min (by path
  # length: 1 tile 0.98, 2 tiles 0.52, 3 tiles 0.27; 41% of one path's episodes end by STOP).
  # The same reward on one 20 m tile (benchmarks/cliff_open_floor.yaml, no cliff near): the
  # ants walk the 10 m east in 0.97 of the episodes after 614k env steps.
  progress_reward: 60.0     # per 3 m tile
  alive_bonus: 1.0
  ctrl_cost: 0.5
  goal_bonus: 100.0
  fall_penalty: 0.0         # a fall forfeits the alive bonus still to come
  upright_min: 0.0          # an ant on its side does not get up again: that is a fall
  quit_penalty: 50.0        # the ant's own STOP short of the goal: the sampled STOP head's small
                            # chance per step adds up over a long last segment (42% of the 3-tile
                            # paths' episodes ended by a chosen STOP without it, none with it)
  center_cost: 0.0          # shaping towards the centre line; 60 (resumed at 8.78M steps) gave
                            # 0.58-0.70 over the next 1M steps, no better than without
  # The earlier recipe paid progress only (5 per tile, no alive bonus, no control cost, goal
  # bonus 1): its ants learned to lunge onto a near tile and tip over, 0.30-0.39 on the
  # single-segment paths from 1M to 5.5M env steps (83-88% on 1-tile paths, 5-19% on 3-tile
  # ones). Its variants did no better (single-segment paths, 1 thread each, two runs side by
  # side): a floor under the torque noise (min_std 0.2) 0.35 after 3.86M; gamma 0.995 0.38
  # after 3.3M; 32 minibatches 0.35 at 4.9M; a fall penalty of 5 with quitting charged as a
  # fall 0.16-0.28; env.fall_forfeits_progress=true 0.11-0.31; a control cost of 0.005 0.35
  # after 4.08M; upright_min 0.5 0.33 after 1.81M; an alive bonus of 0.05 with goal bonus 10
  # (and progress 5 per tile) made the ants idle: 0.17 after 1.09M.
agent:
  hidden: [64, 64]          # subpolicy MLP (tanh)
  activation: tanh
  stop_bias: -7.0           # subtasks of up to 500 steps: p(STOP) ~ 1e-3 per step at init;
                            # the paper's -3 (p ~ 0.05, for 15-step subtasks) gave 12-step
                            # episodes and completion 0.03 after 140k steps here
  log_std_init: -0.5
  min_std: 0.2              # floor under the torque noise; without one the noise collapses
                            # (sigma 0.6 -> 0.1 by 1.2M steps with the earlier reward);
                            # loss.entropy_coef=0.01 instead makes sigma explode (the bonus is
                            # the unclipped Gaussian's entropy): 0.24-0.34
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
  lr_final: 0.0             # decayed linearly over 14M env steps (the usual PPO schedule): at
  anneal_frames: 14000000   # constant 3e-4 the evaluation hovered at 0.55-0.75 from 2.9M to 8.8M
  max_grad_norm: 0.5        # steps; decaying from 7.27M on lifted it to 0.74-0.85. This recipe
                            # from scratch: 0.98 on the single-segment paths after 13.5M steps
                            # (150 min at 1 thread; sampled 0.96), >= 0.8 from 6.76M on
collector:
  frames_per_batch: 2048    # 64 steps of each of the 32 ants per update
  max_episodes: null
eval:
  mode: mean                # the clipped mean torques and the likelier STOP choice, as MuJoCo
                            # policies are usually evaluated (the benchmark also prints sampled)
  every: 50
  episodes_per_task: 16
  n_envs: 32
