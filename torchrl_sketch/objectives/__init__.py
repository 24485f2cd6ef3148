"""Losses of the modular agent (arXiv 1611.01796, eq. 2-3), one per file, as TorchRL
``LossModule`` subclasses."""

from torchrl_sketch.objectives.continuous import ContinuousSketchLoss
from torchrl_sketch.objectives.sketch_ac import SketchActorCriticLoss

__all__ = ["SketchActorCriticLoss", "ContinuousSketchLoss"]
