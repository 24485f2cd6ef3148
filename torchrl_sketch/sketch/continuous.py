"""The sketch layer for worlds with a continuous action (arXiv 1611.01796, §3).

:class:`~torchrl_sketch.SketchEnv` appends STOP to a discrete action space as index ``|A|``.
A continuous action (the cliff world's 8 motor torques) has no index to append, so here
``A+ = A x {go, STOP}`` is carried by two action entries:

- ``"action"``: the world's continuous action (its own spec, e.g. ``Bounded(-1, 1, (B, 8))``);
- ``"stop"`` (long ``(B,)``, ``Categorical(2)``): 1 = STOP. A STOP row leaves the world
  unchanged (its ``"action"`` is ignored), advances the sketch pointer and costs one step,
  exactly as in :class:`SketchEnv`; so does a STOP forced by the subtask cap
  (``force_stop`` in the observation).

A subpolicy over ``A+`` is then a Bernoulli STOP head and a density over ``A`` (its log-prob
``log p(stop) + (1 - stop) log p(a | go)``).

Worlds may pay more than the goal reward (the cliff world of paper §4.2: progress, a goal bonus,
a fall penalty). Such a world overrides the ``TaskWorld`` hooks ``failed()`` (bool ``(B,)``: an irrecoverable
failure, which terminates) and ``reward(pay, failed)`` (float ``(B,)``: its reward for the last
step, given where the layer pays the goal); the defaults (never failed, ``pay.float()``) give
the goal reward of :class:`SketchEnv`. Because the reward is then shaped, the observation also
holds ``success`` (bool): the 0/1 reward :class:`SketchEnv` would pay at this step (the goal in
``"goal"`` mode, the goal at the sketch's end in ``"sketch_end"`` mode): task completion for
curricula and evaluation.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

import torch
from tensordict import TensorDictBase
from torchrl.data import Binary, Categorical, Composite

from torchrl_sketch.envs.base import TaskWorld, step_output
from torchrl_sketch.sketch.discrete import SketchEnv

__all__ = ["ContinuousSketchEnv"]


class ContinuousSketchEnv(SketchEnv):
    """Sketch-augmented MDP over a task world whose action is continuous.

    Args:
        world: the task world; its ``action_spec`` must be floating point.
        sketches: task name -> symbol names; ``None``: ``world.rules.sketches``.
        symbols: the symbol vocabulary; ``None``: ``world.rules.symbols`` or first appearance.
        max_steps: time limit (``truncated`` after it).
        max_subtask_steps: low-level steps after which STOP is forced.
        reward_on: ``"goal"`` or ``"sketch_end"`` (see :class:`SketchEnv`); a world's shaped
            reward and failure termination apply in both.
        max_sketch_len: ``L_max``, the padded sketch length (default: the longest sketch).
        quit_is_failure: if true, a sketch ended by STOP short of success is charged as a
            failure by the world's reward (its fall penalty, say): otherwise, with a fall
            penalty, quitting early is the safe choice that a learner finds first.
        quit_penalty: subtracted from the reward when the agent's own STOP (not one forced by
            ``max_subtask_steps``) ends the sketch short of success and the world has not
            failed. A sampled STOP head has a small chance to quit at every step, and on a
            long last segment (hundreds of steps) these chances add up; with no reward after
            a quit, nothing but this penalty teaches the head that quitting forfeits the goal.
        carry: agent state carried between steps (see :class:`SketchEnv`).

    Examples:
        >>> from torchrl.envs.utils import check_env_specs
        >>> from torchrl_sketch.envs import CliffEnv
        >>> env = ContinuousSketchEnv(CliffEnv(batch_size=[2], seed=0))
        >>> check_env_specs(env)
        >>> sorted(env.full_action_spec.keys())
        ['action', 'stop']
        >>> td = env.reset()
        >>> td["action"] = env.full_action_spec["action"].zero()
        >>> td["stop"] = torch.ones(2, dtype=torch.long)  # STOP: the ants do not move
        >>> env.step(td)["next", "sketch_step"].tolist()
        [1, 1]
    """

    _state_names = ("task", "sketch_step", "subtask_steps", "steps", "success")
    supports_partial_steps = True  # honours TorchRL's "_step" mask (see _live_rows)

    def __init__(
        self,
        world: TaskWorld,
        sketches: Mapping[str, Sequence[str]] | Sequence[tuple[str, Sequence[str]]] | None = None,
        symbols: Sequence[str] | None = None,
        max_steps: int = 1000,
        max_subtask_steps: int = 500,
        reward_on: str = "goal",
        max_sketch_len: int | None = None,
        quit_is_failure: bool = False,
        quit_penalty: float = 0.0,
        carry: Mapping[str, int] | None = None,
    ) -> None:
        self.quit_is_failure = bool(quit_is_failure)
        self.quit_penalty = float(quit_penalty)
        if not math.isfinite(self.quit_penalty) or self.quit_penalty < 0:
            raise ValueError(f"quit_penalty={quit_penalty!r}: expected a finite number >= 0")
        if not isinstance(world, TaskWorld):
            raise TypeError(f"world must be a TaskWorld, got {type(world).__name__}")
        if not world.action_spec.dtype.is_floating_point:
            raise TypeError(
                f"{type(world).__name__} has a discrete action ({world.action_spec.dtype}); "
                "use SketchEnv, which adds STOP as one more action index"
            )
        self.success = torch.zeros(world.num_envs, dtype=torch.bool, device=world.device)
        super().__init__(
            world, sketches, symbols, max_steps=max_steps, max_subtask_steps=max_subtask_steps,
            reward_on=reward_on, max_sketch_len=max_sketch_len, carry=carry,
        )  # fmt: skip
        self.n_actions = self.stop_action = None  # no STOP index: see the "stop" entry

    def _make_specs(self) -> None:
        super()._make_specs()
        B, dev = self.batch_size, self.device
        obs = self.observation_spec.clone()
        obs["success"] = Binary(shape=B, dtype=torch.bool, device=dev)
        self.observation_spec = obs
        self.full_action_spec = Composite(
            action=self.world.action_spec.clone(),
            stop=Categorical(2, shape=B, dtype=torch.long, device=dev),
            shape=B,
            device=dev,
        )

    def _observe(
        self, rows: torch.Tensor | None = None, world_obs: dict[str, torch.Tensor] | None = None
    ) -> dict[str, torch.Tensor]:
        success = self.success if rows is None else self.success[rows]
        return {**super()._observe(rows, world_obs), "success": success.clone()}

    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs) -> TensorDictBase:
        if kwargs.get("restore") is None:
            self.success[self.world.reset_rows_from(tensordict)] = False
        return super()._reset(tensordict, **kwargs)

    def _stop_input(self, tensordict: TensorDictBase) -> torch.Tensor:
        stop = tensordict.get("stop", None)
        if stop is None:
            return torch.zeros(self.num_envs, dtype=torch.bool, device=self.device)
        if stop.numel() != self.num_envs:
            raise ValueError(
                f"stop of shape {tuple(stop.shape)}: expected one STOP flag per env, shape "
                f"({self.num_envs},)"
            )
        stop = stop.reshape(self.num_envs)
        bad = (stop != 0) & (stop != 1)  # NaN included
        if bad.any():
            row = int(bad.nonzero()[0, 0])
            raise ValueError(
                f"stop={stop[row].item()} (row {row}) is not a STOP flag: expected 0 or 1"
            )
        return stop.to(self.device) != 0

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        world = self.world
        action = world.validate_action(tensordict.get("action"))
        chosen = self._stop_input(tensordict)
        live = self._live_rows(tensordict)
        self._take_carried(tensordict, live)
        stop = chosen | (self.subtask_steps >= self.max_subtask_steps)
        if live is not None:
            stop &= live
        world.advance(action, ~stop if live is None else ~stop & live)
        self.steps += 1 if live is None else live
        stepped = self.subtask_steps + (1 if live is None else live)
        self.subtask_steps = torch.where(stop, 0, stepped)
        self.sketch_step += stop
        ended = self.sketch_step >= self.sketch_len[self.task]
        goal = world.goal()
        failed = world.failed()
        if self.reward_on == "goal":
            pay, terminated = goal, goal | ended | failed
        else:
            pay, terminated = ended & goal, ended | failed
        charged = failed | (ended & ~pay) if self.quit_is_failure else failed
        reward = world.reward(pay, charged)
        if self.quit_penalty:
            quits = chosen & ended & ~pay & ~failed
            reward = reward - self.quit_penalty * quits.to(reward.dtype)
        truncated = (self.steps >= self.max_steps) & ~terminated
        if live is None:
            self.success = pay.clone()
        else:  # the rows left out report nothing new: no reward, not done
            self.success = torch.where(live, pay, self.success)
            reward = torch.where(live, reward, 0.0)
            terminated, truncated = terminated & live, truncated & live
        obs = self._observe()
        return step_output(obs, reward, terminated, truncated, self.batch_size, self.device)

    def _live_rows(self, tensordict: TensorDictBase) -> torch.Tensor | None:
        """TorchRL's partial steps: the rows that ``tensordict``'s ``"_step"`` mask steps
        (None: every row). A row left out keeps its world state, its counters and its carried
        state, and reports no reward and no done, so an evaluation can leave the ants that
        have finished their episode standing instead of paying for their physics."""
        live = tensordict.get("_step", None)
        if live is None:
            return None
        if live.numel() != self.num_envs or live.dtype != torch.bool:
            raise ValueError(
                f"_step of shape {tuple(live.shape)} and dtype {live.dtype}: expected one bool "
                f"per env, shape ({self.num_envs},)"
            )
        return live.reshape(self.num_envs).to(self.device)
