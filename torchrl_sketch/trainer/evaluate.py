"""Task completion of a policy on fresh worlds (the paper's measure, §4.3): mean final 0/1
success per task, with sampled actions by default."""

from __future__ import annotations

import time
from collections.abc import Callable

import torch
from torch import nn
from torchrl.envs.utils import ExplorationType, set_exploration_type

from torchrl_sketch.sketch import SketchEnv

__all__ = ["EVAL_MODES", "exploration_for", "evaluate", "final_episodes", "final_minutes"]

EVAL_MODES = {"sample": ExplorationType.RANDOM, "mean": ExplorationType.DETERMINISTIC}


def exploration_for(mode: str) -> ExplorationType:
    """The exploration type of an evaluation ``mode``: ``"sample"`` draws the actions (the
    paper's evaluation), ``"mean"`` takes each distribution's mode (for a continuous policy
    the clipped mean torques and the likelier STOP flag, as continuous-control papers report)."""
    if mode not in EVAL_MODES:
        raise ValueError(f"eval.mode={mode!r}: expected one of {list(EVAL_MODES)}")
    return EVAL_MODES[mode]


def final_episodes(cfg) -> int:
    """Episodes per task of a run's final evaluation: ``eval.final_episodes_per_task``, else
    ``eval.episodes_per_task``."""
    e = cfg.eval
    n = e.episodes_per_task if e.final_episodes_per_task is None else e.final_episodes_per_task
    if n < 1:
        raise ValueError(f"eval.final_episodes_per_task={n}: expected at least one episode")
    return int(n)


def final_minutes(cfg) -> float | None:
    """A run's final evaluation time limit: ``eval.final_minutes``, else 10% of a time-bounded
    run's budget (at least a minute), else none."""
    if cfg.eval.final_minutes is not None:
        return cfg.eval.final_minutes
    budget = cfg.collector.max_minutes
    return None if budget is None else max(1.0, 0.1 * budget)


@torch.no_grad()
def evaluate(
    env: SketchEnv,
    actor: nn.Module,
    episodes_per_task: int,
    max_steps: int = 100_000,
    mode: str = "sample",
    progress: Callable[[int], None] | None = None,
    deadline: float | None = None,
    counts: torch.Tensor | None = None,
) -> torch.Tensor:
    """Task completion of ``actor``: mean final 0/1 success per task.

    ``mode="sample"`` (default) samples the actions, ``"mean"`` takes their mode (see
    :func:`exploration_for`).

    The success is ``("next", "success")`` where the env writes it (worlds with a shaped
    reward), else the final reward.

    Runs in rounds: every row starts one episode (tasks drawn uniformly among the tasks still
    short of ``episodes_per_task``) and the round ends when every row has finished it. Only
    that first episode of each row counts, so quick episodes (often the successes) are not
    over-represented, as they would be if episodes were counted as they finish. Where the env
    ``supports_partial_steps`` (the cliff world's layer), the rows that have finished are left
    out of the round's further steps (TorchRL's ``"_step"`` mask), so their physics is not paid.

    ``progress`` is called with the number of episodes counted whenever some finish;
    evaluation stops early at ``deadline`` (a ``time.monotonic()`` time) or after
    ``max_steps`` steps. ``counts`` (a float tensor of one entry per task), if given, receives
    the episodes counted per task, so a caller can tell a short evaluation from a full one.
    """
    n_tasks = len(env.task_names)
    wins = torch.zeros(n_tasks)
    count = torch.zeros(n_tasks)
    short = torch.ones(n_tasks)
    steps = 0
    partial = getattr(env, "supports_partial_steps", False)

    def more() -> bool:
        return steps < max_steps and (deadline is None or time.monotonic() < deadline)

    with set_exploration_type(exploration_for(mode)):
        while short.sum() > 0 and more():
            env.task_probs = short
            td = env.reset()
            pending = torch.ones(env.batch_size[0], dtype=torch.bool, device=env.device)
            while pending.any() and more():
                td = actor(td)
                if partial:
                    td.set("_step", pending.clone())
                data, td = env.step_and_maybe_reset(td)
                steps += 1
                done = data["next", "done"].reshape(-1) & pending
                if done.any():
                    task = data["task"][done].cpu()
                    count.index_add_(0, task, torch.ones(task.numel()))
                    won = data.get(("next", "success"), None)
                    won = data["next", "reward"] if won is None else won
                    wins.index_add_(0, task, won.reshape(-1)[done].float().cpu())
                    pending &= ~done
                    if progress is not None:
                        progress(int(count.clamp(max=episodes_per_task).sum()))
            short = (count < episodes_per_task).float()
    if counts is not None:
        counts.copy_(count)
    return wins / count.clamp_min(1)
