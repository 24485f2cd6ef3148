"""Training: typed configuration, builders, the loop, evaluation, checkpoints and logging.

- :mod:`.config`: every option and its default, once (Hydra structured configs);
- :mod:`.checks`: the start-up checks beyond types (recipe, modes, device);
- :mod:`.builders`: worlds, sketch envs, optimizer, curriculum, collector from a config;
- :mod:`.steps`, :mod:`.overlap`, :mod:`.episodes`: the collectors (slices into a reused
  buffer, the same in a thread beside the learner, whole episodes);
- :mod:`.loop`: :class:`Trainer`;
- :mod:`.evaluate`: task completion on fresh worlds;
- :mod:`.generalize`: zero-shot evaluation on held-out tasks;
- :mod:`.replay`: the off-policy learner (a replay buffer) of the Q automaton;
- :mod:`.checkpoint`: exact resume and warm starts;
- :mod:`.logging`: TorchRL loggers and the learning-curve plot.
"""

from torchrl_sketch.trainer.builders import ENVS, make_sketch_env, make_world
from torchrl_sketch.trainer.checkpoint import FORMAT_VERSION, CheckpointError, transfer_critic
from torchrl_sketch.trainer.config import ConfigError, make_config
from torchrl_sketch.trainer.evaluate import EVAL_MODES, evaluate, exploration_for
from torchrl_sketch.trainer.generalize import NoZeroShot, zero_shot
from torchrl_sketch.trainer.loop import Trainer, TrainingDiverged

__all__ = [
    "Trainer",
    "TrainingDiverged",
    "CheckpointError",
    "ConfigError",
    "ENVS",
    "NoZeroShot",
    "EVAL_MODES",
    "FORMAT_VERSION",
    "evaluate",
    "exploration_for",
    "make_config",
    "make_sketch_env",
    "make_world",
    "transfer_critic",
    "zero_shot",
]
