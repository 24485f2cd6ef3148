"""The crafting world (arXiv 1611.01796, §4.2, Fig. 2a; appendix): rules, maps and the env."""

from .maps import parse_craft_map
from .rules import CraftRules, CraftTask, load_craft_rules
from .world import CraftEnv

__all__ = ["CraftEnv", "CraftRules", "CraftTask", "load_craft_rules", "parse_craft_map"]
