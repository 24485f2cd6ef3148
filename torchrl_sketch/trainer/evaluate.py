"""Task completion of a policy on fresh worlds (the paper's measure, §4.3): mean final 0/1
success per task, with sampled actions by default."""

from __future__ import annotations

import time
from collections.abc import Callable

import torch
from tensordict import TensorDict
from torch import nn
from torchrl.envs.utils import ExplorationType, set_exploration_type

from torchrl_sketch.sketch import SketchEnv

__all__ = [
    "EVAL_MODES", "deal_tasks", "exploration_for", "evaluate", "final_episodes", "final_minutes"
]  # fmt: skip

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


def deal_tasks(count: torch.Tensor, episodes_per_task: int, n_rows: int) -> torch.Tensor:
    """The task of each of ``n_rows`` rows in an evaluation round: the episodes still owed
    (``episodes_per_task - count`` of each task) dealt evenly, the next episode to the task
    with the fewest counted, ties by task index; rows beyond what is owed deal the owed
    episodes again (they are counted too, as a drawn round's overshoot is).

    Args:
        count: ``(n_tasks,)`` episodes counted so far per task.
        episodes_per_task: episodes wanted per task.
        n_rows: rows in the round (``>= 1``).

    Returns:
        long ``(n_rows,)`` task indices.

    Raises:
        ValueError: no task is short of ``episodes_per_task``.

    Example (3 tasks, 4 rows; the first task already has its 2):
        >>> deal_tasks(torch.tensor([2.0, 0.0, 1.0]), 2, 4).tolist()
        [1, 1, 2, 1]
    """
    count = count.long()
    owed = (episodes_per_task - count).clamp_min(0)
    if int(owed.sum()) == 0:
        raise ValueError(f"deal_tasks: no task owes an episode (counts {count.tolist()})")
    task = torch.repeat_interleave(torch.arange(count.numel()), owed)
    # the k-th owed episode of task t becomes that task's (count_t + k)-th: deal by it
    first = torch.cumsum(owed, 0) - owed
    nth = count[task] + torch.arange(task.numel()) - first[task]
    slots = task[torch.sort(nth * count.numel() + task).indices]
    return slots.repeat(-(-n_rows // slots.numel()))[:n_rows]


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

    Runs in rounds: every row starts one episode (the episodes still owed dealt evenly among
    the rows, :func:`deal_tasks`, so that ``episodes_per_task`` times the number of tasks
    episodes take as few rounds as the rows allow) and the round ends when every row has
    finished it. Only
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
    n_rows = env.batch_size[0]
    wins = torch.zeros(n_tasks)
    count = torch.zeros(n_tasks)
    steps = 0
    partial = getattr(env, "supports_partial_steps", False)

    def more() -> bool:
        return steps < max_steps and (deadline is None or time.monotonic() < deadline)

    with set_exploration_type(exploration_for(mode)):
        while bool((count < episodes_per_task).any()) and more():
            dealt = deal_tasks(count, episodes_per_task, n_rows).to(env.device)
            td = env.reset(
                TensorDict({"task": dealt}, batch_size=env.batch_size, device=env.device)
            )
            pending = torch.ones(n_rows, dtype=torch.bool, device=env.device)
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
    if counts is not None:
        counts.copy_(count)
    return wins / count.clamp_min(1)
