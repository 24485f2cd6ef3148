"""Slices of the running worlds into one reused buffer: the trainer's default collector.

:class:`StepCollector` yields what TorchRL's ``Collector`` yields for a batched env with
``frames_per_batch = n_envs * T``: a ``(n_envs, T)`` TensorDict of the steps of every world,
each step's ``"next"`` entries beside its root ones, the worlds carried on between batches (an
episode cut at a batch's end goes on in the next one). It does less per step: the policy and
``step_and_maybe_reset`` are called directly, each step's entries are copied into a buffer
allocated once, and entries nobody reads (``exclude``, e.g. the dense crafting observation
when the agent reads its non-zeros) are never stored. The yielded batch is that buffer: the
next batch overwrites it (clone it to keep it), or, with ``buffers=2``, the one after it.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator
from contextlib import nullcontext

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase
from tensordict.utils import NestedKey
from torchrl.envs import EnvBase
from torchrl.envs.utils import ExplorationType, set_exploration_type

from torchrl_sketch.trainer.episodes import worlds_of

__all__ = ["StepCollector"]


class StepCollector:
    """``T = frames_per_batch / n_envs`` steps of every world per batch, into a reused buffer.

    Args:
        env: a batched env with one batch dimension (a sketch env, or any TorchRL env with
            ``step_and_maybe_reset``).
        policy: the actor, called under ``torch.no_grad`` on each step's root entries.
        frames_per_batch: transitions per batch, a multiple of ``n_envs``.
        exclude: entries not to store (root keys; their ``"next"`` twins are dropped too).
        exploration_type: the policy's interaction mode (sampling, as TorchRL's ``Collector``);
            None leaves it as it is (a policy that fixes its own, in a thread: tensordict's
            interaction mode is process-wide, and setting it here would change another
            thread's).
        buffers: buffers to take turns (2: a batch stays intact while the next is collected,
            as :class:`~torchrl_sketch.trainer.overlap.OverlapCollector` needs).

    Examples:
        >>> from torchrl_sketch import SketchEnv
        >>> from torchrl_sketch.envs import CraftEnv
        >>> from torchrl_sketch.modules import SketchPolicy, make_actor
        >>> env = SketchEnv(CraftEnv(batch_size=[4], seed=0))
        >>> actor = make_actor(SketchPolicy(env.symbols, 1024, env.n_actions))
        >>> batch = next(iter(StepCollector(env, actor, frames_per_batch=20)))
        >>> batch.shape, batch["next", "reward"].shape
        (torch.Size([4, 5]), torch.Size([4, 5, 1]))
    """

    def __init__(
        self,
        env: EnvBase,
        policy: TensorDictModuleBase,
        frames_per_batch: int,
        exclude: Iterable[NestedKey] = (),
        exploration_type: ExplorationType | None = ExplorationType.RANDOM,
        buffers: int = 1,
    ) -> None:
        self.n_envs = worlds_of(env, "StepCollector")
        if int(frames_per_batch) < 1 or int(frames_per_batch) % self.n_envs:
            raise ValueError(
                f"frames_per_batch={frames_per_batch} must be a positive multiple of the env's "
                f"{self.n_envs} worlds"
            )
        self.env, self.policy = env, policy
        self.frames_per_batch = int(frames_per_batch)
        self.steps = self.frames_per_batch // self.n_envs
        self.exclude = [k if isinstance(k, str) else tuple(k) for k in exclude]
        self.exploration_type = exploration_type
        if int(buffers) < 1:
            raise ValueError(f"buffers={buffers}: expected at least one buffer")
        self.n_buffers = int(buffers)
        self._buffers: list[TensorDictBase] = []
        # per buffer, per key, one view per time step: the per-step copy is a list of copy_
        self._pairs: list[list[tuple[NestedKey, list[torch.Tensor]]]] = []
        self._turn = 0  # the buffer the next batch fills
        self.reset()  # as TorchRL's Collector: the worlds start when the collector is built

    # ------------------------------------------------------------------ TorchRL collector API
    def reset(self, **kwargs) -> TensorDictBase:
        """Resets the env (``reset(restore=env_state)`` resumes a checkpoint's worlds); the next
        batch starts from there."""
        self._td = self.env.reset(**kwargs)
        return self._td

    def shutdown(self) -> None:
        """Nothing to release (single process)."""

    def __iter__(self) -> Iterator[TensorDictBase]:
        while True:
            yield self.next_batch()

    # ------------------------------------------------------------------ collection
    def _allocate(self, step: TensorDictBase) -> None:
        drop = set(self.exclude) | {("next", k) if isinstance(k, str) else ("next", *k)
                                    for k in self.exclude}  # fmt: skip
        keys = [k for k in step.keys(True, True) if k not in drop]
        kept = step.select(*keys)
        for _ in range(self.n_buffers):
            buf = kept.unsqueeze(1).expand(self.n_envs, self.steps).clone()
            self._buffers.append(buf)
            self._pairs.append([(k, list(buf.get(k).unbind(1))) for k in keys])

    def stored_keys(self) -> list[NestedKey]:
        """The entries each batch holds (known after the first batch)."""
        return [k for k, _ in self._pairs[0]] if self._pairs else []

    @torch.no_grad()
    def put_batch(self, batch: TensorDictBase) -> TensorDictBase:
        """Writes ``batch`` (a checkpoint's batch collected ahead) into the buffer the next
        batch would fill, as if it had been collected there; returns that buffer."""
        if tuple(batch.batch_size) != (self.n_envs, self.steps):
            raise ValueError(
                f"a batch of shape {tuple(batch.batch_size)} does not fit this collector's "
                f"({self.n_envs}, {self.steps})"
            )
        if not self._buffers:
            self._allocate(batch[:, 0])
        turn = self._turn
        buf = self._buffers[turn]
        for key, _ in self._pairs[turn]:
            buf.get(key).copy_(batch.get(key))
        self._turn = (turn + 1) % self.n_buffers
        return buf

    @torch.no_grad()
    def next_batch(self) -> TensorDictBase:
        """The next ``T`` steps of every world, as a ``(n_envs, T)`` TensorDict (the buffer)."""
        td, turn = self._td, self._turn
        mode = self.exploration_type
        with nullcontext() if mode is None else set_exploration_type(mode):
            for t in range(self.steps):
                out, td = self.env.step_and_maybe_reset(self.policy(td))
                if not self._buffers:
                    self._allocate(out)
                for key, views in self._pairs[turn]:
                    views[t].copy_(out.get(key))
        self._td, self._turn = td, (turn + 1) % self.n_buffers
        return self._buffers[turn]
