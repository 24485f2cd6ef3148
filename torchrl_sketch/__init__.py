"""torchrl-sketch: modular multitask RL with policy sketches (arXiv 1611.01796) on TorchRL."""

from torchrl_sketch.envs import CraftEnv, TaskWorld, load_craft_rules
from torchrl_sketch.sketch import SketchEnv

__all__ = ["CraftEnv", "TaskWorld", "load_craft_rules", "SketchEnv"]
__version__ = "0.1.0"
