"""torchrl-sketch: modular multitask RL with policy sketches (arXiv 1611.01796) on TorchRL.

Layers, each a sub-package:

- :mod:`torchrl_sketch.envs`: the batched task worlds (crafting, maze, cliff) and their contract;
- :mod:`torchrl_sketch.sketch`: the sketch layer over any world (STOP, pointer, ``symbol``);
- :mod:`torchrl_sketch.modules`: routed subpolicies, critics, observation statistics;
- :mod:`torchrl_sketch.objectives`: the actor-critic losses;
- :mod:`torchrl_sketch.curriculum`: Algorithm 2;
- :mod:`torchrl_sketch.agents`: agents by name;
- :mod:`torchrl_sketch.trainer`: configuration, builders, the training loop, evaluation,
  checkpoints, logging; :mod:`torchrl_sketch.train` is the Hydra CLI,
  :mod:`torchrl_sketch.evaluate` evaluates and records a checkpoint;
- :mod:`torchrl_sketch.gymnasium_env`: the worlds behind the sketch layer as Gymnasium envs
  (``gymnasium.make("torchrl_sketch/Craft-v0")``) and a batched ``VectorEnv``.
"""

import os as _os
import sys as _sys

# torch's OpenMP threads spin after each parallel op by default and take the second core from
# the worlds' and the sparse layers' own kernel threads; waiting passively makes two threads
# pay (docs/experiments.md). libgomp reads this when torch loads: set only if torch is not
# loaded yet, never over the user's own setting.
if "torch" not in _sys.modules:
    _os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

from torchrl_sketch.envs import CliffEnv, CraftEnv, MazeEnv, TaskWorld, load_craft_rules  # noqa: E402
from torchrl_sketch.gymnasium_env import SketchGymEnv, SketchVectorEnv, register_envs  # noqa: E402
from torchrl_sketch.sketch import ContinuousSketchEnv, SketchEnv  # noqa: E402

__all__ = [
    "CliffEnv",
    "ContinuousSketchEnv",
    "CraftEnv",
    "MazeEnv",
    "SketchEnv",
    "SketchGymEnv",
    "SketchVectorEnv",
    "TaskWorld",
    "load_craft_rules",
]
__version__ = "0.1.0"

register_envs()  # gymnasium.make / make_vec("torchrl_sketch/Craft-v0"), Maze-v0, Cliff-v0
