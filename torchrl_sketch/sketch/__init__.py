"""The sketch layer (arXiv 1611.01796, §3): any task world plus a table of sketches gives the
sketch-augmented MDP over ``S x B`` (STOP action, sketch pointer, ``symbol`` key).

- :class:`SketchEnv` (:mod:`.discrete`): STOP as one more action index ``|A|``;
- :class:`ContinuousSketchEnv` (:mod:`.continuous`): a continuous ``"action"`` plus a separate
  ``"stop"`` flag.

Both drive the world only through its public contract
(:class:`~torchrl_sketch.envs.TaskWorld`).
"""

from torchrl_sketch.sketch.continuous import ContinuousSketchEnv
from torchrl_sketch.sketch.discrete import REWARD_MODES, SketchEnv

__all__ = ["SketchEnv", "ContinuousSketchEnv", "REWARD_MODES"]
