"""The sketch layer (Andreas, Klein & Levine 2017, arXiv 1611.01796, §3).

:class:`SketchEnv` turns any :class:`~torchrl_sketch.envs.TaskWorld` and a table of sketches into
the sketch-augmented MDP over ``S x B``: the sketch pointer lives in the observation, so policies
stay stateless and value estimators can evaluate ``"next"`` states.

Observations added to the world's own:

- ``task`` (long): index into ``env.task_names``;
- ``sketch`` (long ``[L_max]``): the task's symbol indices, padded with ``n_symbols``;
- ``sketch_step`` (long): position of the current subtask in the sketch;
- ``symbol`` (long): ``sketch[sketch_step]``, the routing key (the last symbol once the sketch is
  passed, so that it always names a subpolicy);
- ``subtask_steps`` (long): low-level steps taken in the current subtask;
- ``force_stop`` (bool): the action taken in this state is replaced by STOP (the subtask cap is
  reached); learners must not train on such transitions.

Actions: the world's ``|A|`` actions plus STOP (index ``|A|``). STOP advances the pointer, leaves
the world unchanged and costs one step; passing the last symbol ends the episode.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import torch
from tensordict import TensorDictBase
from torchrl.data import Binary, Bounded, Categorical, Composite, Unbounded
from torchrl.envs import EnvBase

from torchrl_sketch.envs.base import (
    RowResetMixin,
    TaskDistribution,
    TaskWorld,
    check_discrete_action,
    step_output,
)

__all__ = ["SketchEnv", "REWARD_MODES"]

REWARD_MODES = ("goal", "sketch_end")


class SketchEnv(TaskDistribution, RowResetMixin, EnvBase):
    """Sketch-augmented MDP over a batched task world.

    Args:
        world: the task world (its batch size, device and generator are used).
        sketches: task name -> sequence of symbol names; ``None`` takes the world's default
            table (``world.rules.sketches``). Only these tasks are run (a subset of the world's
            tasks is fine, e.g. to hold tasks out).
        symbols: the symbol vocabulary, in index order; ``None`` = the world's vocabulary if it
            has one (``world.rules.symbols``), else order of first appearance.
        max_steps: time limit (``truncated`` after it).
        max_subtask_steps: low-level steps after which STOP is forced.
        reward_on: ``"goal"`` (reward 1 and ``terminated`` at the first step where the goal
            holds) or ``"sketch_end"`` (reward 1 when the sketch is passed with the goal true).
        max_sketch_len: ``L_max``, the padded sketch length (default: the longest sketch).
        carry: agent state the env carries between steps, name -> the value a new episode
            starts from (long, one per row; e.g. ``{"option": -1}`` for the option-critic's
            option in force). Each step takes the value the actor wrote under the name and
            returns it in the next observation; a reset row gets the start value back, and
            :meth:`runtime_state` holds it, so collectors and resumes need nothing else.

    Examples:
        >>> from torchrl.envs.utils import check_env_specs
        >>> from torchrl_sketch.envs import CraftEnv
        >>> env = SketchEnv(CraftEnv(batch_size=[4], seed=0))
        >>> check_env_specs(env)
        >>> env.task_probs = [1.0] + [0.0] * 9  # every resetting row gets "make plank"
        >>> td = env.reset()
        >>> td["symbol"].tolist() == [env.symbols.index("get_wood")] * 4
        True
    """

    def __init__(
        self,
        world: TaskWorld,
        sketches: Mapping[str, Sequence[str]] | Sequence[tuple[str, Sequence[str]]] | None = None,
        symbols: Sequence[str] | None = None,
        max_steps: int = 100,
        max_subtask_steps: int = 15,
        reward_on: str = "goal",
        max_sketch_len: int | None = None,
        carry: Mapping[str, int] | None = None,
    ) -> None:
        if not isinstance(world, TaskWorld):
            raise TypeError(f"world must be a TaskWorld, got {type(world).__name__}")
        super().__init__(device=world.device, batch_size=world.batch_size)
        if reward_on not in REWARD_MODES:
            raise ValueError(f"reward_on={reward_on!r} unknown; expected one of {REWARD_MODES}")
        if max_steps < 1 or max_subtask_steps < 1:
            raise ValueError(
                f"max_steps={max_steps} and max_subtask_steps={max_subtask_steps} must be >= 1"
            )
        rules = getattr(world, "rules", None)
        if sketches is None:
            if rules is None:
                raise ValueError(f"{type(world).__name__} has no default sketches; pass sketches=")
            sketches = rules.sketches
        if symbols is None and rules is not None and hasattr(rules, "symbols"):
            symbols = rules.symbols
        self.world = world
        pairs = (
            list(sketches.items())
            if isinstance(sketches, Mapping)
            else [tuple(p) for p in sketches]
        )
        self.task_names = [name for name, _ in pairs]
        dup = sorted({n for n in self.task_names if self.task_names.count(n) > 1})
        if dup:
            raise ValueError(f"duplicate task names {dup} in the sketch table")
        sketches = dict(pairs)
        for name in self.task_names:
            if name not in world.task_names:
                raise ValueError(f"unknown task {name!r}; the world's tasks are {world.task_names}")
        if symbols is None:
            symbols = list(dict.fromkeys(s for sk in sketches.values() for s in sk))
        self.symbols = list(symbols)
        if len(set(self.symbols)) != len(self.symbols):
            raise ValueError(f"duplicate symbols in {self.symbols}")
        lengths = []
        for name, sk in sketches.items():
            if isinstance(sk, str) or len(sk) == 0:
                raise ValueError(
                    f"task {name!r}: the sketch must be a non-empty list of symbols, got {sk!r}"
                )
            for s in sk:
                if s not in self.symbols:
                    raise ValueError(
                        f"task {name!r}: unknown symbol {s!r}; symbols: {self.symbols}"
                    )
            lengths.append(len(sk))
        L = max(lengths) if max_sketch_len is None else int(max_sketch_len)
        too_long = [n for n, sk in sketches.items() if len(sk) > L]
        if too_long:
            raise ValueError(f"sketches of {too_long} are longer than max_sketch_len={L}")
        self.sketches = {n: list(sk) for n, sk in sketches.items()}
        self.max_sketch_len, self.max_steps, self.max_subtask_steps = (
            L,
            int(max_steps),
            int(max_subtask_steps),
        )
        self.reward_on = reward_on
        self.n_actions = world.n_actions + 1
        self.stop_action = world.n_actions
        self.n_symbols = len(self.symbols)
        dev, n_tasks = self.device, len(self.task_names)
        table = torch.full((n_tasks, L), self.n_symbols, dtype=torch.long)
        for i, sk in enumerate(sketches.values()):
            table[i, : len(sk)] = torch.tensor([self.symbols.index(s) for s in sk])
        self.sketch_table = table.to(dev)
        self.sketch_len = torch.tensor(lengths, dtype=torch.long, device=dev)
        self.world_task = torch.tensor([world.task_index(n) for n in self.task_names], device=dev)
        B = self.num_envs = world.num_envs
        self.task = torch.zeros(B, dtype=torch.long, device=dev)
        self.sketch_step = torch.zeros(B, dtype=torch.long, device=dev)
        self.subtask_steps = torch.zeros(B, dtype=torch.long, device=dev)
        self.steps = torch.zeros(B, dtype=torch.long, device=dev)
        self.carry = {str(k): int(v) for k, v in (carry or {}).items()}
        taken = set(world.observation_spec.keys()) | {
            "task", "sketch", "sketch_step", "symbol", "subtask_steps", "force_stop", "success",
        }  # fmt: skip
        clash = sorted(taken & set(self.carry))
        if clash:
            raise ValueError(f"carry={dict(carry)}: {clash} already name observations")
        self.carried = {k: torch.full((B,), v, dtype=torch.long, device=dev)
                        for k, v in self.carry.items()}  # fmt: skip
        self._init_task_probs()
        self._make_specs()

    # ------------------------------------------------------------------ task distribution
    @property
    def rng(self) -> torch.Generator:
        return self.world.rng

    # ------------------------------------------------------------------ specs
    def _make_specs(self) -> None:
        B, dev, L = self.batch_size, self.device, self.max_sketch_len
        world_obs = self.world.observation_spec.clone()
        del world_obs["task"]
        self.observation_spec = Composite(
            **{k: v for k, v in world_obs.items()},
            task=Categorical(len(self.task_names), shape=B, dtype=torch.long, device=dev),
            sketch=Categorical(self.n_symbols + 1, shape=(*B, L), dtype=torch.long, device=dev),
            sketch_step=Categorical(L + 1, shape=B, dtype=torch.long, device=dev),
            symbol=Categorical(self.n_symbols, shape=B, dtype=torch.long, device=dev),
            subtask_steps=Categorical(
                self.max_subtask_steps + 1, shape=B, dtype=torch.long, device=dev
            ),
            force_stop=Binary(shape=B, dtype=torch.bool, device=dev),
            **{k: Unbounded(shape=B, dtype=torch.long, device=dev) for k in self.carry},
            shape=B,
            device=dev,
        )
        self.action_spec = Categorical(self.n_actions, shape=B, dtype=torch.long, device=dev)
        self.reward_spec = Unbounded(shape=(*B, 1), dtype=torch.float32, device=dev)
        self.full_done_spec = Composite(
            done=Bounded(0, 1, shape=(*B, 1), dtype=torch.bool, device=dev),
            terminated=Bounded(0, 1, shape=(*B, 1), dtype=torch.bool, device=dev),
            truncated=Bounded(0, 1, shape=(*B, 1), dtype=torch.bool, device=dev),
            shape=B,
            device=dev,
        )

    # ------------------------------------------------------------------ EnvBase
    def _observe(
        self, rows: torch.Tensor | None = None, world_obs: dict[str, torch.Tensor] | None = None
    ) -> dict[str, torch.Tensor]:
        task, step, sub = self.task, self.sketch_step, self.subtask_steps
        if rows is not None:
            task, step, sub = task[rows], step[rows], sub[rows]
        sketch = self.sketch_table[task]
        pointer = torch.minimum(step, self.sketch_len[task] - 1)
        carried = {k: (v if rows is None else v[rows]).clone() for k, v in self.carried.items()}
        return {
            **(self.world.observe(rows) if world_obs is None else world_obs),
            **carried,
            "task": task.clone(),
            "sketch": sketch,
            "sketch_step": step.clone(),
            "symbol": sketch.gather(1, pointer[:, None]).squeeze(1),
            "subtask_steps": sub.clone(),
            "force_stop": sub >= self.max_subtask_steps,
        }

    _state_names = ("task", "sketch_step", "subtask_steps", "steps")
    # whether _step honours TorchRL's "_step" mask (rows left out keep their state); the
    # discrete worlds are cheap enough to step every row
    supports_partial_steps = False

    def runtime_state(self) -> dict[str, torch.Tensor]:
        """The world's runtime state plus the sketch pointers (see ``TaskWorld.runtime_state``)."""
        state = {f"world.{k}": v for k, v in self.world.runtime_state().items()}
        state.update({name: getattr(self, name).clone() for name in self._state_names})
        state.update({f"carry.{k}": v.clone() for k, v in self.carried.items()})
        state["task_probs"] = self._task_probs.clone()
        return state

    def load_runtime_state(self, state: dict[str, torch.Tensor]) -> None:
        self.world.load_runtime_state(
            {k[6:]: v for k, v in state.items() if k.startswith("world.")}
        )
        for name in self._state_names:
            cur = getattr(self, name)
            if state[name].shape != cur.shape:
                raise ValueError(
                    f"runtime state {name!r} has shape {tuple(state[name].shape)}, expected {tuple(cur.shape)}"
                )
            setattr(self, name, state[name].to(cur.device).clone())
        for k, cur in self.carried.items():
            if f"carry.{k}" not in state:
                raise ValueError(f"runtime state has no carried {k!r} (saved without carry?)")
            cur.copy_(state[f"carry.{k}"])
        self._task_probs = state["task_probs"].to(self.device).clone()

    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs) -> TensorDictBase:
        if kwargs.get("restore") is not None:
            self.load_runtime_state(kwargs["restore"])
            return self._reset_output(torch.arange(self.num_envs, device=self.device))
        rows = self.world.reset_rows_from(tensordict)
        if rows.numel():
            task = self.tasks_for(rows, tensordict)
            self.world.start_episodes(rows, self.world_task[task], tensordict)
            self.task[rows] = task
            self.sketch_step[rows] = 0
            self.subtask_steps[rows] = 0
            self.steps[rows] = 0
            for k, v in self.carried.items():
                v[rows] = self.carry[k]
        return self._reset_output(rows)

    def _take_carried(self, tensordict: TensorDictBase, live: torch.Tensor | None = None) -> None:
        """The carried state the actor wrote (unchanged where it wrote none, or outside
        ``live``)."""
        for k, cur in self.carried.items():
            new = tensordict.get(k, None)
            if new is not None:
                if new.numel() != self.num_envs:
                    raise ValueError(
                        f"carried {k!r} of shape {tuple(new.shape)}: expected one value per "
                        f"env, shape ({self.num_envs},)"
                    )
                new = new.reshape(self.num_envs)
                cur.copy_(new if live is None else torch.where(live, new.to(cur.device), cur))

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        action = check_discrete_action(
            tensordict.get("action"), self.n_actions, self.batch_size, self.device
        )
        self._take_carried(tensordict)
        want_spares = self._begin_step()
        stop = (action == self.stop_action) | (self.subtask_steps >= self.max_subtask_steps)
        self.world.advance(action, ~stop)
        self.steps += 1
        self.subtask_steps = torch.where(stop, 0, self.subtask_steps + 1)
        self.sketch_step += stop
        ended = self.sketch_step >= self.sketch_len[self.task]
        goal = self.world.goal()
        if self.reward_on == "goal":
            reward = goal
            terminated = goal | ended
        else:
            reward = ended & goal
            terminated = ended
        truncated = (self.steps >= self.max_steps) & ~terminated
        obs = self._observe_step(self.world, terminated | truncated, want_spares)
        return step_output(obs, reward, terminated, truncated, self.batch_size, self.device)

    def _set_seed(self, seed: int | None) -> None:
        self.world.set_seed(seed, static_seed=True)

    # ------------------------------------------------------------------ conveniences
    def render(self, mode: str = "rgb_array", index: int = 0):
        """Renders row ``index``: ``mode="frame"`` the annotated frame (board, task, the
        sketch with the current subtask highlighted, inventory, legend: the world's
        ``render_frames``), other modes the world's own ``render``."""
        if mode == "frame":
            import importlib

            package = type(self.world).__module__.rsplit(".", 1)[0]
            frames = importlib.import_module(f"{package}.render").render_frames(self)
            return frames[index]
        return self.world.render(mode, index)

    def describe(self, index: int = 0) -> str:
        """The task, sketch and pointer of row ``index``, as text."""
        t = int(self.task[index])
        sk = self.sketches[self.task_names[t]]
        pointer = int(self.sketch_step[index])
        marked = [f"[{s}]" if i == pointer else s for i, s in enumerate(sk)]
        return f"{self.task_names[t]}: {' '.join(marked)} (subtask step {int(self.subtask_steps[index])})"
