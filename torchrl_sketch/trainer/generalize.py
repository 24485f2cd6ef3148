"""Zero-shot evaluation on held-out tasks (arXiv 1611.01796, §4.5, Table 1's "0-shot" column).

A run trained with ``env.holdout`` never drew the held-out tasks; :func:`zero_shot` runs its
policy on them from their sketches, with no parameter update, under the multitask column's
protocol (fresh worlds, sampled actions, every task to at least ``episodes_per_task``
episodes). The modular agent runs the concatenated subpolicies of a held-out sketch; the Joint
agent reads the held-out sketch's encoding. Agents whose sketch layer runs one symbol per task
(Independent, option-critic) have no policy for a task they never saw: the paper's "—".
"""

from __future__ import annotations

import torch

from torchrl_sketch.agents import sketch_table
from torchrl_sketch.trainer.builders import make_sketch_env, split_tasks
from torchrl_sketch.trainer.evaluate import evaluate

__all__ = ["NoZeroShot", "zero_shot"]


class NoZeroShot(ValueError):
    """The agent has no zero-shot cell (it cannot run a task it was not trained on)."""


def zero_shot(
    trainer,
    episodes_per_task: int = 500,
    n_envs: int = 1000,
    seed: int | None = None,
    mode: str | None = None,
) -> dict[str, float]:
    """Completion per held-out task of ``trainer``'s evaluation policy, from the tasks'
    sketches, with no parameter update.

    Args:
        trainer: a :class:`~torchrl_sketch.trainer.Trainer` whose config has ``env.holdout``.
        episodes_per_task: at least this many episodes per held-out task.
        n_envs: worlds stepped together.
        seed: the fresh worlds' seed (default: the run's seed + 424242).
        mode: ``"sample"`` or ``"mean"`` (default: ``eval.mode``).

    Raises:
        NoZeroShot: the agent runs one policy per task (Independent, option-critic).
        ValueError: the run holds no task out.
    """
    cfg = trainer.cfg
    world = trainer.env.world
    _, held = split_tasks(cfg, world.rules.sketches)
    if not held:
        raise ValueError("zero-shot needs env.holdout: this run trained on every task")
    if sketch_table(cfg, held).symbols is not None:
        raise NoZeroShot(
            f"agent {cfg.agent.name!r} has no zero-shot cell: its sketch layer runs one "
            "task-unique symbol per task, so it has no policy for a task it was not trained on"
        )
    seed = cfg.seed + 424242 if seed is None else int(seed)
    with torch.random.fork_rng():
        torch.manual_seed(seed)
        env = make_sketch_env(cfg, n_envs, seed, held_out=True, evaluation=True)
        per_task = evaluate(env, trainer.eval_actor, episodes_per_task, mode=mode or cfg.eval.mode)
    return dict(zip(env.task_names, per_task.tolist()))
