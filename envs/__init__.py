"""Batched task worlds of torchrl-sketch (installed as ``torchrl_sketch.envs``)."""

from .base import TaskWorld
from .cliff import CliffEnv, CliffRules, CliffTask, load_cliff_rules
from .craft import CraftEnv, CraftRules, CraftTask, load_craft_rules, parse_craft_map
from .maze import MazeEnv, MazeRules, MazeTask, load_maze_rules, parse_maze_map

__all__ = [
    "TaskWorld",
    "CraftEnv",
    "CraftRules",
    "CraftTask",
    "load_craft_rules",
    "parse_craft_map",
    "CliffEnv",
    "CliffRules",
    "CliffTask",
    "load_cliff_rules",
    "MazeEnv",
    "MazeRules",
    "MazeTask",
    "load_maze_rules",
    "parse_maze_map",
]
