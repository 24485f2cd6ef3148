"""The cliff world (arXiv 1611.01796, §4.2, Fig. 2b): paths, the MuJoCo ant, reward and env."""

from .reward import CliffReward
from .rules import CliffRules, CliffTask, load_cliff_rules
from .world import CliffEnv

__all__ = ["CliffEnv", "CliffReward", "CliffRules", "CliffTask", "load_cliff_rules"]
