"""Shared plumbing of the batched task worlds.

A *task world* is a batched, stateful TorchRL ``EnvBase`` whose every row runs one task of a
task table and exposes a goal predicate for it. Each world implements four hooks on batched
tensors and this base class turns them into ``_reset``/``_step`` (reward 1 and ``terminated`` at
the goal, ``truncated`` at the time limit). The sketch layer (:class:`torchrl_sketch.SketchEnv`)
drives the same hooks directly, so that its STOP action can leave the world untouched.

Hooks (all batched over the env's single batch dimension ``B``):

- ``_reset_rows(rows, task, tensordict)``: start new episodes in the rows ``rows`` (long
  indices) for the world tasks ``task``; ``tensordict`` is the reset input (it may carry
  explicit layouts).
- ``_advance(action, active)``: apply ``action`` (long, ``(B,)``) in the rows where ``active``
  is true (``None`` = every row); other rows stay exactly as they are.
- ``_goal()``: bool ``(B,)``, the goal predicate of each row's task in its current state.
- ``_world_observe(rows=None)``: dict of observation tensors, matching ``_world_observation_specs()``,
  for every row or for the rows ``rows``.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.data import Bounded, Categorical, Composite, TensorSpec, Unbounded
from torchrl.envs import EnvBase

__all__ = ["TaskWorld", "RowResetMixin", "sample_tasks", "check_batch_size", "check_probs"]


def check_batch_size(batch_size: int | Sequence[int] | torch.Size) -> torch.Size:
    """Returns ``batch_size`` as a one-dimensional ``torch.Size`` of at least one env.

    Raises:
        ValueError: if the batch size is not one positive integer.
    """
    if isinstance(batch_size, int):
        batch_size = [batch_size]
    size = torch.Size(batch_size)
    if len(size) != 1 or size[0] < 1:
        raise ValueError(
            f"batch_size={list(size)} is not supported: expected one dimension with at least "
            "one env, e.g. batch_size=[1024]"
        )
    return size


def check_probs(probs: torch.Tensor | Sequence[float], n: int, what: str) -> torch.Tensor:
    """Validates a probability vector over ``n`` items (any non-negative weights, sum > 0)."""
    p = torch.as_tensor(probs, dtype=torch.float32).detach().flatten()
    if p.numel() != n:
        raise ValueError(f"{what} has {p.numel()} entries, expected one per task ({n})")
    if not torch.isfinite(p).all() or (p < 0).any() or p.sum() <= 0:
        raise ValueError(
            f"{what}={p.tolist()} is not a distribution: expected finite non-negative weights "
            "with a positive sum"
        )
    return p / p.sum()


def sample_tasks(probs: torch.Tensor, n: int, generator: torch.Generator) -> torch.Tensor:
    """Draws ``n`` task indices from ``probs`` (on the generator's device)."""
    return torch.multinomial(probs, n, replacement=True, generator=generator)


class RowResetMixin:
    """Partial resets whose cost grows with the rows reset, not with the batch.

    TorchRL's ``reset`` merges a full-batch reset output into the input with ``torch.where``
    over every key. Through ``reset()`` (and so ``maybe_reset``/``step_and_maybe_reset`` and the
    collectors), a partial reset here computes observations for the reset rows only and copies
    them into fresh tensors at those rows; the tensors of the previous step (which the caller
    may still hold as ``"next"`` data) are never written. A direct ``_reset`` call, as
    ``TransformedEnv`` makes, gets the ordinary full-batch output.

    Subclasses call :meth:`_reset_output` at the end of their ``_reset``.

    A subclass may also hand over *spares* (:meth:`_observe_step`): for an output tensor of its
    last step, a second tensor with the same values that nothing else holds. The merge then
    writes the reset rows into the spare in place instead of copying the whole tensor; a spare
    is used only for the very tensor it was made for, unmodified since (its version counter),
    and only in the reset that follows that step. Where three spares in a row go unused (a
    ``TransformedEnv`` merges resets itself, for instance), no more are made.
    """

    _rows_only_reset = False
    _pending_rows: torch.Tensor | None = None
    _spares: dict | None = None
    _spare_misses = 0

    def _begin_step(self) -> bool:
        """Called at the start of each step: drops an unused spare; returns whether making
        spares still pays."""
        if self._spares is not None:
            self._spare_misses += 1
            self._spares = None
        return self._spare_misses < 3

    def _observe_step(self, world, done: torch.Tensor, want_spares: bool) -> dict:
        """The step's observation (``self._observe``); where rows are done and ``world`` can
        make spares, from ``world._world_observe_with_spares`` with the spares kept for the
        merge that follows."""
        if want_spares and world._spares_useful and bool(done.any()):
            pair = world._world_observe_with_spares()
            if pair is not None:
                obs = self._observe(world_obs=pair[0])
                self._spares = {k: (obs[k], obs[k]._version, v) for k, v in pair[1].items()}
                return obs
        return self._observe()

    def reset(self, tensordict: TensorDictBase | None = None, **kwargs) -> TensorDictBase:
        self._rows_only_reset = tensordict is not None
        try:
            return super().reset(tensordict, **kwargs)
        finally:
            self._rows_only_reset = False
            self._pending_rows = None

    def _reset_output(self, rows: torch.Tensor) -> TensorDictBase:
        """Reset output: the reset rows only when the caller's merge allows it, else all rows."""
        if self._rows_only_reset and rows.numel() < self.num_envs:
            self._pending_rows, obs, batch = rows, self._observe(rows), torch.Size([rows.numel()])
        else:
            obs, batch = self._observe(), self.batch_size
        zeros = torch.zeros((*batch, 1), dtype=torch.bool, device=self.device)
        return TensorDict(
            {**obs, "done": zeros, "terminated": zeros.clone(), "truncated": zeros.clone()},
            batch_size=batch,
            device=self.device,
        )

    def _reset_proc_data(self, tensordict, tensordict_reset):
        rows, self._pending_rows = self._pending_rows, None
        if rows is None:
            return super()._reset_proc_data(tensordict, tensordict_reset)
        keys = list(tensordict_reset.keys(True, True))
        present = set(tensordict.keys(True, True))
        if not all(k in present for k in keys):  # nothing to merge into: the full output
            self._rows_only_reset = False
            return super()._reset_proc_data(tensordict, self._reset_output(rows))
        tensordict.pop("_reset", None)
        spares, self._spares = self._spares or {}, None
        used = False
        for key in keys:
            cur, new = tensordict.get(key), tensordict_reset.get(key)
            spare = spares.get(key)
            if spare is not None and spare[0] is cur and spare[1] == cur._version:
                tensordict.set(key, spare[2].index_copy_(0, rows, new))
                used = True
            else:
                tensordict.set(key, cur.index_copy(0, rows, new))
        if spares:
            self._spare_misses = 0 if used else self._spare_misses + 1
        return tensordict


class TaskWorld(RowResetMixin, EnvBase):
    """Base class of the batched task worlds (crafting, maze, cliff).

    Args:
        task_names: the world's task names, in task-index order.
        n_actions: number of world actions ``|A|``.
        batch_size: number of envs, ``[n]`` with ``n >= 1``.
        device: where every state tensor lives.
        max_steps: time limit of the stand-alone world (``truncated`` after it).
        seed: seed of the world's ``torch.Generator``.
    """

    batch_locked = True
    _spares_useful = False  # worlds with _world_observe_with_spares set it where it pays

    def __init__(
        self,
        *,
        task_names: Sequence[str],
        n_actions: int,
        batch_size: int | Sequence[int] | torch.Size,
        device: torch.device | str | None = None,
        max_steps: int = 100,
        seed: int | None = None,
    ) -> None:
        batch_size = check_batch_size(batch_size)
        device = torch.device("cpu" if device is None else device)
        super().__init__(device=device, batch_size=batch_size)
        if max_steps < 1:
            raise ValueError(f"max_steps={max_steps} must be a positive number of steps")
        self.task_names = list(task_names)
        self.n_actions = int(n_actions)
        self.max_steps = int(max_steps)
        self.num_envs = batch_size[0]
        self.rng = torch.Generator(device=device)
        self.rng.manual_seed(0 if seed is None else int(seed))
        self.task = torch.zeros(self.num_envs, dtype=torch.long, device=device)
        self.steps = torch.zeros(self.num_envs, dtype=torch.long, device=device)
        self._task_probs = torch.full(
            (len(self.task_names),), 1.0 / len(self.task_names), device=device
        )

    # ------------------------------------------------------------------ task distribution
    @property
    def task_probs(self) -> torch.Tensor:
        """Distribution of the task given to each resetting row (uniform by default)."""
        return self._task_probs

    @task_probs.setter
    def task_probs(self, probs: torch.Tensor | Sequence[float]) -> None:
        self._task_probs = check_probs(probs, len(self.task_names), "task_probs").to(self.device)

    def task_index(self, name: str) -> int:
        """Index of the task called ``name``."""
        try:
            return self.task_names.index(name)
        except ValueError:
            raise ValueError(f"unknown task {name!r}; expected one of {self.task_names}") from None

    # ------------------------------------------------------------------ runtime state
    _state_names: tuple[str, ...] = ("task", "steps")

    def runtime_state(self) -> dict[str, torch.Tensor]:
        """Every tensor of the running worlds and the generator state (for exact resumption).

        Pass it back with ``env.reset(restore=state)`` (also through ``Collector.reset``).
        """
        state = {name: getattr(self, name).clone() for name in self._state_names}
        state["rng"] = self.rng.get_state()
        state["task_probs"] = self._task_probs.clone()
        return state

    def load_runtime_state(self, state: dict[str, torch.Tensor]) -> None:
        """Restores :meth:`runtime_state` output (shapes must match this env's)."""
        for name in self._state_names:
            cur, new = getattr(self, name), state.get(name)
            if new is None or new.shape != cur.shape:
                raise ValueError(
                    f"runtime state {name!r} has shape {None if new is None else tuple(new.shape)}, "
                    f"expected {tuple(cur.shape)}"
                )
            setattr(self, name, new.to(device=cur.device, dtype=cur.dtype).clone())
        self.rng.set_state(state["rng"])
        self._task_probs = state["task_probs"].to(self.device).clone()

    # ------------------------------------------------------------------ hooks
    def _world_observation_specs(self) -> dict[str, TensorSpec]:
        raise NotImplementedError

    def _reset_rows(
        self, rows: torch.Tensor, task: torch.Tensor, tensordict: TensorDictBase | None
    ) -> None:
        raise NotImplementedError

    def _advance(self, action: torch.Tensor, active: torch.Tensor | None) -> None:
        raise NotImplementedError

    def _goal(self) -> torch.Tensor:
        raise NotImplementedError

    def _world_observe(self, rows: torch.Tensor | None = None) -> dict[str, torch.Tensor]:
        raise NotImplementedError

    def _observe(
        self, rows: torch.Tensor | None = None, world_obs: dict[str, torch.Tensor] | None = None
    ) -> dict[str, torch.Tensor]:
        task = self.task if rows is None else self.task[rows]
        world_obs = self._world_observe(rows) if world_obs is None else world_obs
        return {**world_obs, "task": task.clone()}

    def _world_observe_with_spares(
        self,
    ) -> tuple[dict[str, torch.Tensor], dict[str, torch.Tensor]] | None:
        """Optional hook: the full observation and, for some of its keys, a second copy made
        in the same pass (cheaper than copying later); ``None`` where the world has none."""
        return None

    # ------------------------------------------------------------------ helpers for subclasses
    def check_actions(self, action: torch.Tensor, n: int) -> torch.Tensor:
        """Returns ``action`` as long ``(B,)``, raising on values outside ``0..n-1``."""
        if action.shape != self.batch_size:
            action = action.reshape(self.batch_size)
        lo, hi = torch.aminmax(action)
        if lo < 0 or hi >= n:
            bad = action[(action < 0) | (action >= n)][0].item()
            raise ValueError(f"action {bad} is outside the action space: expected 0..{n - 1}")
        return action.long()

    def reset_rows_from(self, tensordict: TensorDictBase | None) -> torch.Tensor:
        """Row indices that ``tensordict``'s ``"_reset"`` mask selects (all rows if absent)."""
        if tensordict is not None and "_reset" in tensordict.keys():
            mask = tensordict.get("_reset").reshape(self.num_envs)
            return mask.nonzero().squeeze(-1)
        return torch.arange(self.num_envs, device=self.device)

    def tasks_for(self, rows: torch.Tensor, tensordict: TensorDictBase | None) -> torch.Tensor:
        """World task of each resetting row: the input's ``"task"`` if given, else sampled."""
        if tensordict is not None and "task" in tensordict.keys():
            task = tensordict.get("task").reshape(self.num_envs).to(self.device)[rows].long()
            if task.numel() and (task.min() < 0 or task.max() >= len(self.task_names)):
                raise ValueError(
                    f"task {task.tolist()} outside 0..{len(self.task_names) - 1} ({self.task_names})"
                )
            return task
        return sample_tasks(self._task_probs, rows.numel(), self.rng)

    # ------------------------------------------------------------------ EnvBase
    def _make_specs(self) -> None:
        B = self.batch_size
        self.observation_spec = Composite(
            **self._world_observation_specs(),
            task=Categorical(len(self.task_names), shape=B, dtype=torch.long, device=self.device),
            shape=B,
            device=self.device,
        )
        self.action_spec = Categorical(
            self.n_actions, shape=B, dtype=torch.long, device=self.device
        )
        self.reward_spec = Unbounded(shape=(*B, 1), dtype=torch.float32, device=self.device)
        self.full_done_spec = Composite(
            done=Bounded(0, 1, shape=(*B, 1), dtype=torch.bool, device=self.device),
            terminated=Bounded(0, 1, shape=(*B, 1), dtype=torch.bool, device=self.device),
            truncated=Bounded(0, 1, shape=(*B, 1), dtype=torch.bool, device=self.device),
            shape=B,
            device=self.device,
        )

    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs) -> TensorDictBase:
        if kwargs.get("restore") is not None:
            self.load_runtime_state(kwargs["restore"])
            return self._reset_output(torch.arange(self.num_envs, device=self.device))
        rows = self.reset_rows_from(tensordict)
        if rows.numel():
            task = self.tasks_for(rows, tensordict)
            self._reset_rows(rows, task, tensordict)
            self.task[rows] = task
            self.steps[rows] = 0
        return self._reset_output(rows)

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        action = self.check_actions(tensordict.get("action"), self.n_actions)
        want_spares = self._begin_step()
        self._advance(action, None)
        self.steps += 1
        terminated = self._goal().unsqueeze(-1)
        truncated = (self.steps >= self.max_steps).unsqueeze(-1) & ~terminated
        return TensorDict(
            {
                **self._observe_step(self, terminated | truncated, want_spares),
                "reward": terminated.float(),
                "done": terminated | truncated,
                "terminated": terminated,
                "truncated": truncated,
            },
            batch_size=self.batch_size,
            device=self.device,
        )

    def _set_seed(self, seed: int | None) -> None:
        if seed is not None:
            self.rng.manual_seed(int(seed))
