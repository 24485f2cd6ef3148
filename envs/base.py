"""The world contract: what every batched task world implements and what the base makes of it.

A *task world* is a batched, stateful TorchRL ``EnvBase`` whose every row runs one task of a
task table and exposes a goal predicate for it (the environments of arXiv 1611.01796, §4.2).
Each world fills the public hooks of :class:`TaskWorld` on batched tensors (``B`` = the env's
single batch dimension) and the base turns them into ``_reset`` / ``_step``: reward at the goal
(or the world's own reward), ``terminated`` at the goal or at a failure, ``truncated`` at the
time limit. The sketch layers (:class:`torchrl_sketch.SketchEnv` and its continuous variant)
drive the same hooks directly, so that their STOP action can leave the world untouched (paper
§3).

Also here, written once for the worlds and the sketch layers: the step output
(:func:`step_output`), the discrete action check (:func:`check_discrete_action`) and the task
distribution that resetting rows draw their task from (:class:`TaskDistribution`).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.data import Bounded, Categorical, Composite, TensorSpec, Unbounded
from torchrl.envs import EnvBase

from .checks import (
    check_batch_size,
    check_discrete_action,
    check_probs,
    check_row_probs,
    sample_row_tasks,
    sample_tasks,
)
from .resets import RowResetMixin, reset_output

__all__ = [
    "TaskWorld",
    "TaskDistribution",
    "RowResetMixin",
    "step_output",
    "reset_output",
    "check_discrete_action",
    "sample_tasks",
    "check_batch_size",
    "check_probs",
]


def step_output(
    obs: Mapping[str, torch.Tensor],
    reward: torch.Tensor,
    terminated: torch.Tensor,
    truncated: torch.Tensor,
    batch_size: Sequence[int] | torch.Size,
    device: torch.device | str | None,
) -> TensorDict:
    """A step's output, as every world and sketch layer returns it from ``_step``.

    Args:
        obs: the observation tensors of the new state.
        reward: the reward of each row, ``(B,)`` or ``(B, 1)``, any real or bool dtype.
        terminated: bool ``(B,)`` or ``(B, 1)``: the episode ended (goal, failure, sketch end).
        truncated: bool ``(B,)`` or ``(B, 1)``: the time limit cut the episode.
        batch_size: the env's batch size ``(B,)``.
        device: the output's device.

    Returns:
        ``{**obs, "reward"}`` with ``"reward"`` float32 ``(B, 1)`` and ``"done"``,
        ``"terminated"``, ``"truncated"`` bool ``(B, 1)`` (``done = terminated | truncated``).

    Examples:
        >>> out = step_output({}, torch.tensor([1.0, 0.0]), torch.tensor([True, False]),
        ...                   torch.tensor([False, True]), torch.Size([2]), "cpu")
        >>> out["done"].squeeze(-1).tolist(), out["reward"].shape
        ([True, True], torch.Size([2, 1]))
    """
    shape = (*batch_size, 1)
    terminated, truncated = terminated.reshape(shape), truncated.reshape(shape)
    return TensorDict(
        {
            **obs,
            "reward": reward.to(torch.float32).reshape(shape),
            "done": terminated | truncated,
            "terminated": terminated,
            "truncated": truncated,
        },
        batch_size=batch_size,
        device=device,
    )


class TaskDistribution:
    """The distribution of the task that each resetting row draws (uniform by default).

    Used by :class:`TaskWorld` (over the world's tasks) and by the sketch layers (over the
    tasks of their sketch table). The host provides ``task_names``, ``num_envs``, ``device``
    and ``rng`` (a ``torch.Generator``) and calls :meth:`_init_task_probs` once those exist.
    """

    task_names: list[str]
    _task_probs: torch.Tensor

    def _init_task_probs(self) -> None:
        n = len(self.task_names)
        self._task_probs = torch.full((n,), 1.0 / n, device=self.device)

    @property
    def task_probs(self) -> torch.Tensor:
        """Distribution of the task given to each resetting row; set it between batches.

        ``(n_tasks,)``: every resetting row draws from it (the default, uniform). ``(num_envs,
        n_tasks)``: row ``i`` draws from row ``i``'s own distribution (several runs sharing
        one batch of worlds, each block of rows with its run's curriculum)."""
        return self._task_probs

    @task_probs.setter
    def task_probs(self, probs: torch.Tensor | Sequence[float]) -> None:
        p = torch.as_tensor(probs)
        n = len(self.task_names)
        if p.ndim == 2:
            self._task_probs = check_row_probs(p, self.num_envs, n, "task_probs").to(self.device)
        else:
            self._task_probs = check_probs(p, n, "task_probs").to(self.device)

    def draw_tasks(self, n: int) -> torch.Tensor:
        """Draws ``n`` task indices from :attr:`task_probs` with ``self.rng``."""
        if self._task_probs.ndim == 2:
            raise ValueError(
                f"draw_tasks({n}): task_probs holds one distribution per row "
                f"{tuple(self._task_probs.shape)}; draw for given rows with tasks_for(rows, None)"
            )
        return sample_tasks(self._task_probs, n, self.rng)

    def tasks_for(self, rows: torch.Tensor, tensordict: TensorDictBase | None) -> torch.Tensor:
        """Task of each resetting row: the reset input's ``"task"`` if given, else drawn.

        Args:
            rows: long indices of the rows being reset.
            tensordict: the reset input (or ``None``).

        Returns:
            long ``(len(rows),)`` task indices.

        Raises:
            ValueError: a given task outside ``0..len(task_names) - 1``.
        """
        if tensordict is not None and "task" in tensordict.keys():
            task = tensordict.get("task").reshape(self.num_envs).to(self.device)[rows].long()
            if task.numel() and (task.min() < 0 or task.max() >= len(self.task_names)):
                raise ValueError(
                    f"task {task.tolist()} outside 0..{len(self.task_names) - 1} ({self.task_names})"
                )
            return task
        if self._task_probs.ndim == 2:  # one distribution per row
            return sample_row_tasks(self._task_probs[rows], self.rng)
        return self.draw_tasks(rows.numel())


class TaskWorld(TaskDistribution, RowResetMixin, EnvBase):
    """Base class of the batched task worlds (crafting, maze, cliff): the world contract.

    A world implements :meth:`world_observation_specs`, :meth:`reset_rows`, :meth:`advance`,
    :meth:`goal` and :meth:`observe`, and may override :meth:`failed`, :meth:`reward`,
    :meth:`validate_action` and :meth:`observe_with_spares`. The base owns the task and step
    counters, the generator, the task distribution, the specs of the task and done entries,
    ``_reset`` and one stand-alone ``_step`` for every world.

    Args:
        task_names: the world's task names, in task-index order.
        n_actions: number of world actions ``|A|`` (the action dimension of a continuous one).
        batch_size: number of envs, ``[n]`` with ``n >= 1``.
        device: where every state tensor lives.
        max_steps: time limit of the stand-alone world (``truncated`` after it).
        seed: seed of the world's ``torch.Generator``.
    """

    batch_locked = True
    #: whether :meth:`observe_with_spares` pays (set by worlds that implement it)
    spares_useful: bool = False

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
        self._init_task_probs()

    def task_index(self, name: str) -> int:
        """Index of the task called ``name``."""
        try:
            return self.task_names.index(name)
        except ValueError:
            raise ValueError(f"unknown task {name!r}; expected one of {self.task_names}") from None

    # ------------------------------------------------------------------ runtime state
    _state_names: tuple[str, ...] = ("task", "steps")
    _state_attrs: Mapping[str, str] = {}  # state key -> attribute, where the two differ

    def runtime_state(self) -> dict[str, torch.Tensor]:
        """Every tensor of the running worlds and the generator state (for exact resumption).

        Pass it back with ``env.reset(restore=state)`` (also through ``Collector.reset``).
        """
        state = {n: getattr(self, self._state_attrs.get(n, n)).clone() for n in self._state_names}
        state["rng"] = self.rng.get_state()
        state["task_probs"] = self._task_probs.clone()
        return state

    def load_runtime_state(self, state: dict[str, torch.Tensor]) -> None:
        """Restores :meth:`runtime_state` output (shapes must match this env's)."""
        for name in self._state_names:
            attr = self._state_attrs.get(name, name)
            cur, new = getattr(self, attr), state.get(name)
            if new is None or new.shape != cur.shape:
                raise ValueError(
                    f"runtime state {name!r} has shape {None if new is None else tuple(new.shape)}, "
                    f"expected {tuple(cur.shape)}"
                )
            setattr(self, attr, new.to(device=cur.device, dtype=cur.dtype).clone())
        self.rng.set_state(state["rng"])
        self._task_probs = state["task_probs"].to(self.device).clone()

    # ------------------------------------------------------------------ the contract
    def world_observation_specs(self) -> dict[str, TensorSpec]:
        """Specs of the world's own observation entries (without ``"task"``).

        Returns:
            key -> spec with leading batch shape ``(B,)``, matching :meth:`observe`.
        """
        raise NotImplementedError(f"{type(self).__name__} does not define world_observation_specs")

    def reset_rows(
        self, rows: torch.Tensor, task: torch.Tensor, tensordict: TensorDictBase | None = None
    ) -> None:
        """Starts new episodes in rows ``rows`` for the world tasks ``task`` (world state only).

        Args:
            rows: long indices of the rows to reset.
            task: long world task index of each of those rows.
            tensordict: the reset input; it may carry explicit layouts (``"layout"``).
        """
        raise NotImplementedError(f"{type(self).__name__} does not define reset_rows")

    def advance(self, action: torch.Tensor, active: torch.Tensor | None = None) -> None:
        """Applies ``action`` in the rows where ``active`` is true; other rows stay as they are.

        Args:
            action: the world action of every row, as :meth:`validate_action` returns it.
            active: bool ``(B,)``, the rows that act; ``None``: every row.
        """
        raise NotImplementedError(f"{type(self).__name__} does not define advance")

    def goal(self) -> torch.Tensor:
        """The goal predicate of each row's task in its current state.

        Returns:
            bool ``(B,)``.
        """
        raise NotImplementedError(f"{type(self).__name__} does not define goal")

    def failed(self) -> torch.Tensor:
        """An irrecoverable failure in each row (it terminates the episode: the cliff's fall).

        Returns:
            bool ``(B,)``; by default all false.
        """
        return torch.zeros(self.num_envs, dtype=torch.bool, device=self.device)

    def reward(self, goal: torch.Tensor, failed: torch.Tensor) -> torch.Tensor:
        """The world's reward for the last :meth:`advance`.

        Args:
            goal: bool ``(B,)``, where the goal reward is paid (the goal, or the goal at the
                sketch's end).
            failed: bool ``(B,)``, where failure is charged.

        Returns:
            float ``(B,)``; by default ``goal.float()`` (reward 1 at the goal, paper §4.2).
        """
        return goal.float()

    def observe(self, rows: torch.Tensor | None = None) -> dict[str, torch.Tensor]:
        """The world's own observation (no ``"task"``), matching :meth:`world_observation_specs`.

        Args:
            rows: long indices of the rows to observe; ``None``: every row.

        Returns:
            key -> tensor with leading dimension ``len(rows)`` (or ``B``).
        """
        raise NotImplementedError(f"{type(self).__name__} does not define observe")

    def observe_with_spares(
        self,
    ) -> tuple[dict[str, torch.Tensor], dict[str, torch.Tensor]] | None:
        """The full observation and, for some of its keys, a second copy made in the same pass
        (cheaper than copying later), used by partial resets (see :mod:`.resets`).

        Returns:
            ``(observation, spares)``, or ``None`` where the world makes none (the default).
        """
        return None

    def validate_action(self, action: torch.Tensor) -> torch.Tensor:
        """Checks the world's action (by default a discrete one over ``n_actions``).

        Args:
            action: the ``"action"`` entry of the step input.

        Returns:
            the action as :meth:`advance` takes it (here long ``(B,)``).

        Raises:
            ValueError: naming the bad value and the valid range.
        """
        return check_discrete_action(action, self.n_actions, self.batch_size, self.device)

    def start_episodes(
        self, rows: torch.Tensor, task: torch.Tensor, tensordict: TensorDictBase | None = None
    ) -> None:
        """Starts new episodes: :meth:`reset_rows`, then the rows' task and step counters.

        Args:
            rows: long indices of the rows to reset.
            task: long world task index of each of those rows.
            tensordict: the reset input (see :meth:`reset_rows`).
        """
        self._check_layout_keys(tensordict)
        self.reset_rows(rows, task, tensordict)
        self.task[rows] = task
        self.steps[rows] = 0

    #: the entries a reset input's ``"layout"`` may hold (a world with explicit layouts sets it)
    layout_keys: tuple[str, ...] = ()

    def _check_layout_keys(self, tensordict: TensorDictBase | None) -> None:
        """Refuses layout entries this world does not read, and layout arrays given at the top
        level of the reset input instead of under ``"layout"`` (both were ignored silently)."""
        if tensordict is None or not self.layout_keys:
            return
        keys = set(tensordict.keys())
        known = list(self.layout_keys)
        if "layout" in keys:
            unknown = sorted(set(tensordict.get("layout").keys()) - set(known))
            if unknown:
                raise ValueError(
                    f"reset input layout has {unknown}, which {type(self).__name__} does not "
                    f"read; its layout entries are {known}"
                )
        elif keys & set(known):
            raise ValueError(
                f"reset input has {sorted(keys & set(known))} at its top level: layout arrays go "
                f"under the 'layout' key (TensorDict({{'layout': ...}})); entries: {known}"
            )

    def reset_rows_from(self, tensordict: TensorDictBase | None) -> torch.Tensor:
        """Row indices that ``tensordict``'s ``"_reset"`` mask selects (all rows if absent)."""
        if tensordict is not None and "_reset" in tensordict.keys():
            mask = tensordict.get("_reset").reshape(self.num_envs)
            return mask.nonzero().squeeze(-1)
        return torch.arange(self.num_envs, device=self.device)

    def _observe(
        self, rows: torch.Tensor | None = None, world_obs: dict[str, torch.Tensor] | None = None
    ) -> dict[str, torch.Tensor]:
        task = self.task if rows is None else self.task[rows]
        world_obs = self.observe(rows) if world_obs is None else world_obs
        return {**world_obs, "task": task.clone()}

    # ------------------------------------------------------------------ EnvBase
    def _make_specs(self) -> None:
        B = self.batch_size
        self.observation_spec = Composite(
            **self.world_observation_specs(),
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
            self.start_episodes(rows, self.tasks_for(rows, tensordict), tensordict)
        return self._reset_output(rows)

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        action = self.validate_action(tensordict.get("action"))
        want_spares = self._begin_step()
        self.advance(action, None)
        self.steps += 1
        goal, failed = self.goal(), self.failed()
        terminated = goal | failed
        truncated = (self.steps >= self.max_steps) & ~terminated
        reward = self.reward(goal, failed)
        obs = self._observe_step(self, terminated | truncated, want_spares)
        return step_output(obs, reward, terminated, truncated, self.batch_size, self.device)

    def _set_seed(self, seed: int | None) -> None:
        if seed is not None:
            self.rng.manual_seed(int(seed))
