"""The maze world, the "light world" (arXiv 1611.01796, §4.2): rules, maps and the env."""

from .maps import parse_maze_map
from .rules import MazeRules, MazeTask, load_maze_rules
from .world import MazeEnv

__all__ = ["MazeEnv", "MazeRules", "MazeTask", "load_maze_rules", "parse_maze_map"]
