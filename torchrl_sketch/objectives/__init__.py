"""Losses (arXiv 1611.01796), one per file, as TorchRL ``LossModule`` subclasses: the modular
agent's decoupled actor-critic (eq. 2-3), discrete and continuous, and the baselines' (the
Q automaton's Q-learning, the option-critic's); and the piece that makes TorchRL's stock
losses train on what these do (forced STOPs left out)."""

from torchrl_sketch.objectives.continuous import ContinuousSketchLoss
from torchrl_sketch.objectives.option_critic import OptionCriticLoss
from torchrl_sketch.objectives.q_automaton import QAutomatonLoss
from torchrl_sketch.objectives.sketch_ac import SketchActorCriticLoss
from torchrl_sketch.objectives.stock import DropForcedStops

__all__ = [
    "SketchActorCriticLoss",
    "ContinuousSketchLoss",
    "OptionCriticLoss",
    "QAutomatonLoss",
    "DropForcedStops",
]
