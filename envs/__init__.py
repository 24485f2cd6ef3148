"""Batched task worlds of torchrl-sketch (installed as ``torchrl_sketch.envs``).

The environments of arXiv 1611.01796, §4.2 (crafting, maze and cliff), each a sub-package that
fills the world contract of :class:`TaskWorld` (``base.py``); ``reference/`` holds the
plain-Python scalar worlds the batched ones are checked against.
"""

from .gl import check_gl_backend

check_gl_backend()  # before TorchRL, whose import loads the GL library MUJOCO_GL names

from .base import TaskWorld, step_output  # noqa: E402
from .cliff import CliffEnv, CliffReward, CliffRules, CliffTask, load_cliff_rules  # noqa: E402
from .craft import CraftEnv, CraftRules, CraftTask, load_craft_rules, parse_craft_map  # noqa: E402
from .maze import MazeEnv, MazeRules, MazeTask, load_maze_rules, parse_maze_map  # noqa: E402

__all__ = [
    "TaskWorld",
    "step_output",
    "CraftEnv",
    "CraftRules",
    "CraftTask",
    "load_craft_rules",
    "parse_craft_map",
    "CliffEnv",
    "CliffReward",
    "CliffRules",
    "CliffTask",
    "load_cliff_rules",
    "MazeEnv",
    "MazeRules",
    "MazeTask",
    "load_maze_rules",
    "parse_maze_map",
]
