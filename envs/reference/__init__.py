"""Plain-Python scalar reference worlds, transcribed rule by rule from the paper's worlds.

Deliberately slow (one env, one cell, one step at a time, standard library only): the yardstick
that the batched worlds are checked against in tests and measured against in benchmarks.
"""

from .craft import ScalarCraft
from .maze import ScalarMaze

__all__ = ["ScalarCraft", "ScalarMaze"]
