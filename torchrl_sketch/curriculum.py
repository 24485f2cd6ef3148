"""Curriculum over tasks (Andreas, Klein & Levine 2017, Algorithm 2).

Tasks become active when their sketch length is at most ``l_max``; active tasks are sampled in
proportion to ``1 - r_hat + 0.01`` (so solved tasks keep a share, as in the authors' code);
``l_max`` grows by one (skipping lengths with no task) once every active task reaches
``r_hat >= r_good``. ``r_hat`` is the mean reward of each task's most recent episodes, fed by the
collected batches (:meth:`CurriculumSampler.update`).

Ablations (paper §4.4): ``length_bound=False`` activates every task from the start;
``weighting=False`` samples active tasks uniformly.

With ``period=N`` the sampler follows the authors' released code instead of a running window:
the distribution and ``l_max`` stay fixed for ``N`` updates (:meth:`CurriculumSampler.step`
counts them; 500 in their code), then ``r_hat`` becomes each task's success rate over the
episodes of that period, the distribution is recomputed from it, and ``l_max`` grows when every
active task's rate exceeds ``r_good`` (strictly, as there).
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from tensordict import TensorDictBase

__all__ = ["CurriculumSampler"]


class CurriculumSampler:
    """Task distribution driven by recent per-task rewards.

    Args:
        sketch_lengths: ``|K_tau|`` per task.
        r_good: reward above which a length counts as learned (0.8).
        window: recent episodes per task that ``r_hat`` averages.
        min_episodes: episodes an active task needs before it can count as learned.
        length_bound: grow the task set by sketch length (``False``: all tasks from the start).
        weighting: sample ``~ 1 - r_hat + floor`` (``False``: uniform over active tasks).
        floor: the share kept by solved tasks (0.01).
        task_names: names for logging.
        period: updates between recomputations, over the episodes of the period (the
            authors' code); ``None``: recomputed from the running window after every batch.

    Examples:
        >>> cur = CurriculumSampler([2, 2, 3], window=4, min_episodes=2)
        >>> cur.l_max, cur.probs().tolist()
        (2, [0.5, 0.5, 0.0])
    """

    def __init__(
        self,
        sketch_lengths: Sequence[int],
        r_good: float = 0.8,
        window: int = 200,
        min_episodes: int = 50,
        length_bound: bool = True,
        weighting: bool = True,
        floor: float = 0.01,
        task_names: Sequence[str] | None = None,
        period: int | None = None,
    ) -> None:
        lengths = torch.as_tensor(list(sketch_lengths), dtype=torch.long)
        if lengths.numel() == 0 or (lengths < 1).any():
            raise ValueError(f"sketch_lengths={lengths.tolist()} must be positive, one per task")
        if not 0 < r_good <= 1 or window < 1 or min_episodes < 1 or min_episodes > window:
            raise ValueError(
                f"r_good={r_good} must be in (0, 1], window={window} >= min_episodes={min_episodes} >= 1"
            )
        self.lengths = lengths
        self.n_tasks = lengths.numel()
        self.r_good, self.window, self.min_episodes = float(r_good), int(window), int(min_episodes)
        self.length_bound, self.weighting, self.floor = (
            bool(length_bound),
            bool(weighting),
            float(floor),
        )
        self.task_names = (
            list(task_names) if task_names is not None else [str(i) for i in range(self.n_tasks)]
        )
        # ring buffer of the most recent episode rewards per task
        self.history = torch.zeros(self.n_tasks, self.window)
        self.count = torch.zeros(self.n_tasks, dtype=torch.long)  # episodes seen in total
        self.l_max = int(lengths.min()) if self.length_bound else int(lengths.max())
        self.episodes = 0
        if period is not None and period < 1:
            raise ValueError(f"period={period}: expected a positive number of updates or None")
        self.period = None if period is None else int(period)
        # period mode: this period's reward sums and counts, the last period's rates, updates
        self.period_sum = torch.zeros(self.n_tasks)
        self.period_count = torch.zeros(self.n_tasks, dtype=torch.long)
        self.period_rate = torch.zeros(self.n_tasks)
        self.updates = 0

    # ------------------------------------------------------------------ state
    @property
    def r_hat(self) -> torch.Tensor:
        """Mean reward over each task's last ``window`` episodes (0 before any); with a
        ``period``, the success rate over the last complete period's episodes."""
        if self.period is not None:
            return self.period_rate.clone()
        n = self.count.clamp(max=self.window)
        total = self.history.sum(1)
        return torch.where(n > 0, total / n.clamp_min(1), torch.zeros(()))

    @property
    def active(self) -> torch.Tensor:
        return self.lengths <= self.l_max

    def probs(self) -> torch.Tensor:
        """Sampling distribution over all tasks (zero for inactive ones)."""
        w = (
            (1.0 - self.r_hat).clamp_min(0) + self.floor
            if self.weighting
            else torch.ones(self.n_tasks)
        )
        w = torch.where(self.active, w, torch.zeros(()))
        return w / w.sum()

    def record(self, task: torch.Tensor, reward: torch.Tensor) -> None:
        """Adds finished episodes (task indices and their total rewards, in episode order)."""
        task, reward = task.reshape(-1).long(), reward.reshape(-1).float()
        if task.numel() != reward.numel():
            raise ValueError(f"{task.numel()} tasks and {reward.numel()} rewards differ")
        if task.numel() and (task.min() < 0 or task.max() >= self.n_tasks):
            bad = task[(task < 0) | (task >= self.n_tasks)][0].item()
            raise ValueError(f"task {bad} outside 0..{self.n_tasks - 1}")
        counts = torch.bincount(task, minlength=self.n_tasks)
        for t in counts.nonzero().reshape(-1).tolist():  # a loop over tasks, not episodes
            r = reward[task == t]
            n = r.numel()
            keep = min(n, self.window)  # a ring buffer keeps a task's last `window` episodes
            pos = (int(self.count[t]) + n - keep + torch.arange(keep)) % self.window
            self.history[t, pos] = r[n - keep :]
            self.period_sum[t] += r.sum()
        self.count += counts
        self.period_count += counts
        self.episodes += task.numel()
        if self.period is None:
            self._maybe_advance()

    def step(self) -> None:
        """Counts one update; with a ``period``, every ``period``-th one recomputes ``r_hat``
        from the period's episodes and may raise ``l_max`` (a no-op without a period)."""
        self.updates += 1
        if self.period is None or self.updates % self.period:
            return
        seen = self.period_count > 0
        rate = self.period_sum / self.period_count.clamp_min(1)
        self.period_rate = torch.where(seen, rate, torch.zeros(()))
        act = self.active
        longer = self.length_bound and self.l_max < int(self.lengths.max())
        if longer and seen[act].all() and self.period_rate[act].min() > self.r_good:
            self.l_max = int(self.lengths[self.lengths > self.l_max].min())
            self.period_rate.zero_()  # newly active tasks start at 0, as in the authors' code
        self.period_sum.zero_()
        self.period_count.zero_()

    def _maybe_advance(self) -> None:
        while self.length_bound and self.l_max < int(self.lengths.max()):
            act = self.active
            enough = (self.count[act] >= self.min_episodes).all()
            if not (enough and self.r_hat[act].min() >= self.r_good):
                return
            longer = self.lengths[self.lengths > self.l_max]
            self.l_max = int(longer.min())  # skip lengths with no task

    def update(self, batch: TensorDictBase) -> int:
        """Records every episode that ends in a collected ``batch``; returns how many.

        An episode's reward is read at its last step (both reward modes pay only there):
        ``("next", "success")`` where the env writes it (worlds with a shaped reward, whose
        0/1 success is the task completion), else ``("next", "reward")``.
        """
        done = batch.get(("next", "done")).reshape(-1)
        if not done.any():
            return 0
        task = batch.get("task").reshape(-1)[done]
        reward = batch.get(("next", "success"), None)
        reward = batch.get(("next", "reward")) if reward is None else reward
        reward = reward.reshape(-1)[done].float()
        self.record(task, reward)
        return int(done.sum())

    def log_dict(self) -> dict[str, float]:
        """``l_max``, ``r_hat`` and the probability of every task, for the logger."""
        out: dict[str, float] = {"curriculum/l_max": float(self.l_max)}
        for name, r, p in zip(self.task_names, self.r_hat.tolist(), self.probs().tolist()):
            out[f"curriculum/r_hat/{name}"] = r
            out[f"curriculum/prob/{name}"] = p
        return out

    def state_dict(self) -> dict:
        return {
            "history": self.history.clone(),
            "count": self.count.clone(),
            "l_max": self.l_max,
            "episodes": self.episodes,
            "lengths": self.lengths.clone(),
            "period_sum": self.period_sum.clone(),
            "period_count": self.period_count.clone(),
            "period_rate": self.period_rate.clone(),
            "updates": self.updates,
        }

    def load_state_dict(self, state: dict) -> None:
        if (
            not torch.equal(state["lengths"], self.lengths)
            or state["history"].shape != self.history.shape
        ):
            raise ValueError(
                f"curriculum state for sketch lengths {state['lengths'].tolist()} (window "
                f"{state['history'].shape[1]}) does not fit lengths {self.lengths.tolist()} (window {self.window})"
            )
        self.history.copy_(state["history"])
        self.count.copy_(state["count"])
        self.l_max, self.episodes = int(state["l_max"]), int(state["episodes"])
        if "period_sum" in state:  # checkpoints written before the period mode lack them
            self.period_sum.copy_(state["period_sum"])
            self.period_count.copy_(state["period_count"])
            self.period_rate.copy_(state["period_rate"])
            self.updates = int(state["updates"])
