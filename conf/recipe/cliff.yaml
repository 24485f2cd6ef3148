# @package _global_
# Cliff world with continuous subpolicies (torchrl_sketch/modules/gaussian.py): per symbol a
# clipped Normal over the 8 ant torques and a STOP head, an MLP task critic per sketch position,
# observations standardized by running statistics; PPO with GAE and Adam, the usual MuJoCo
# recipe. The reward is Gymnasium Ant-v5's on the path. How these values were chosen:
# docs/experiments.md. `python -m torchrl_sketch.train recipe=cliff`. The agent's part of the
# recipe: conf/recipe_agent/<agent>_cliff.yaml.
defaults:
  - override /env: cliff
  - override /loss: ppo
  - override /optim: adam

env:
  n_envs: 128               # ants per update (8,192 env steps per batch)
  max_subtask_steps: 150    # a trained ant takes 68 steps for 3 tiles on average, 104 at most
  # training starts that look like a hand-over (evaluation keeps the paper's start)
  start_yaw: 1.57           # heading uniform in +-90 degrees
  start_offset: 0.3         # up to 0.3 tiles off the tile's middle per axis
  start_speed: 0.5          # up to 0.5 m/s in any direction
  start_tail: 3             # up to 3 tiles of path behind the ant, straight or turning
  reward:
    progress: 60.0          # per 3 m tile: Ant-v5's 20 per metre
    alive: 1.0              # Ant-v5's healthy reward
    ctrl: 0.5               # Ant-v5's control cost
    goal: 100.0             # the alive stream the goal ends: alive / (1 - gamma)
    fall: 0.0               # a fall forfeits the alive bonus still to come
  upright_min: 0.0          # an ant on its side has fallen
  quit_penalty: 50.0        # the ant's own STOP short of the goal
loss:
  gamma: 0.99
  entropy_coef: 0.0
  epochs: 10
  minibatches: 8
optim:
  lr: 3.0e-4
  lr_final: 0.0             # decayed linearly over 50M env steps
  anneal_frames: 50000000
  max_grad_norm: 0.5
collector:
  frames_per_batch: 8192    # 64 steps of each of the 128 ants per update
  max_episodes: null
curriculum:
  r_good: 0.6               # the single-segment paths' training success levels off near 0.6
eval:
  mode: mean                # the clipped mean torques and the likelier STOP choice
  every: 50
  episodes_per_task: 4
  n_envs: 64
checkpoint:
  every: 10                 # an update takes about 6 s on one core

recipe: cliff
