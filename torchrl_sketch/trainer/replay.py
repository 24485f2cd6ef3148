"""Off-policy learning from a replay buffer, for agents trained by Q-learning (the Q automaton).

Each collected batch goes into a TorchRL replay buffer (transitions whose action the sketch
layer replaced by a forced STOP are stored with the STOP that ran: the transition is real
experience of STOP); then ``replay_ratio * batch / batch_size`` gradient steps each sample a
minibatch, and every ``target_every`` gradient steps the target network copies the online one.
The exploration rate falls linearly with the env steps taken. Everything the next update
depends on (the buffer, the step counter) is in :meth:`ReplayLearner.state_dict`, so a resume
is exact.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import torch
from tensordict import TensorDict, TensorDictBase
from torch import nn
from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer
from torchrl.data.replay_buffers.samplers import RandomSampler
from torchrl.objectives import HardUpdate, LossModule

from torchrl_sketch.optim import clip_grad_norm_

__all__ = ["ReplayLearner", "compact"]

_DRAW_STEPS = 32  # gradient steps whose minibatches are drawn together (8k rows at 256)


def compact(value: torch.Tensor) -> torch.Tensor:
    """``value`` in a smaller dtype that holds it exactly (uint8 or float16 for floats, int16
    for longs), or unchanged; learners cast back (``.float()``, ``.long()``)."""
    if value.dtype.is_floating_point and value.dtype != torch.float16:
        for dtype in (torch.uint8, torch.float16):
            small = value.to(dtype)
            if torch.equal(small.to(value.dtype), value):
                return small
    elif (
        value.dtype == torch.long
        and value.numel()
        and int(value.min()) >= -(2**15)
        and int(value.max()) < 2**15
    ):
        return value.to(torch.int16)
    return value


class ReplayLearner:
    """Gradient steps on minibatches replayed from past batches.

    Args:
        loss: a loss with a target network (e.g. :class:`~torchrl_sketch.objectives.QAutomatonLoss`).
        egreedy: the exploration module whose ``eps`` this learner sets.
        state_keys: the keys the value network reads (stored for ``s`` and ``s'``).
        stop_action: the STOP action's index (a forced STOP is stored as it).
        buffer_size, batch_size: the replay buffer's capacity and minibatch size.
        replay_ratio: transitions sampled per transition collected.
        target_every: gradient steps between two copies of the online network into the target.
        learn_starts: no gradient step until the buffer holds this many transitions.
        eps_init, eps_end, eps_frames: the exploration rate, from ``eps_init`` to ``eps_end``
            linearly over ``eps_frames`` env steps.
    """

    def __init__(
        self,
        loss: LossModule,
        egreedy: nn.Module,
        state_keys: Sequence[str],
        stop_action: int,
        buffer_size: int = 100_000,
        batch_size: int = 256,
        replay_ratio: float = 4.0,
        target_every: int = 250,
        learn_starts: int = 1_000,
        eps_init: float = 1.0,
        eps_end: float = 0.1,
        eps_frames: int = 500_000,
    ) -> None:
        for name, v in (("buffer_size", buffer_size), ("batch_size", batch_size),
                        ("target_every", target_every), ("eps_frames", eps_frames)):  # fmt: skip
            if int(v) < 1:
                raise ValueError(f"agent.{name}={v}: expected a positive integer")
        if replay_ratio <= 0:
            raise ValueError(f"agent.replay_ratio={replay_ratio}: expected a positive number")
        if not 0.0 <= eps_end <= eps_init <= 1.0:
            raise ValueError(
                f"agent.eps_init={eps_init}, agent.eps_end={eps_end}: expected "
                "0 <= eps_end <= eps_init <= 1"
            )
        self.loss, self.egreedy, self.stop_action = loss, egreedy, int(stop_action)
        self.state_keys = list(state_keys)
        self.batch_size, self.replay_ratio = int(batch_size), float(replay_ratio)
        self.target_every, self.learn_starts = int(target_every), int(learn_starts)
        self.eps_init, self.eps_end, self.eps_frames = (
            float(eps_init),
            float(eps_end),
            int(eps_frames),
        )
        self.buffer_size = int(buffer_size)
        self.buffer = self._make_buffer()
        self.target = HardUpdate(loss, value_network_update_interval=self.target_every)
        self.grad_steps = 0
        self.egreedy.eps.fill_(self.eps_init)

    def _make_buffer(self) -> TensorDictReplayBuffer:
        return TensorDictReplayBuffer(
            storage=LazyTensorStorage(self.buffer_size), sampler=RandomSampler()
        )  # fmt: skip

    def _draw(self, steps: int) -> TensorDictBase:
        """The minibatches of ``steps`` gradient steps, drawn and gathered at once: the same
        rows as ``steps`` draws of ``batch_size`` (one ``randint`` stream, and the buffer does
        not change between the steps of an update), with one gather per entry instead of one
        per entry and step."""
        return self.buffer.sample(steps * self.batch_size)

    def _minibatches(self, steps: int):
        """The minibatches of ``steps`` gradient steps, :data:`_DRAW_STEPS` at a draw."""
        for first in range(0, steps, _DRAW_STEPS):
            yield from self._draw(min(_DRAW_STEPS, steps - first)).split(self.batch_size)

    def eps_at(self, frames: int) -> float:
        """The exploration rate after ``frames`` env steps."""
        done = min(frames / self.eps_frames, 1.0)
        return self.eps_init + (self.eps_end - self.eps_init) * done

    def _transitions(self, batch: TensorDictBase) -> TensorDictBase:
        keys = [*self.state_keys, "action", "force_stop"]
        nxt = [("next", k) for k in (*self.state_keys, "reward", "done", "terminated")]
        flat = batch.select(*keys, *nxt).reshape(-1)
        stop = torch.full_like(flat["action"], self.stop_action)
        flat["action"] = torch.where(flat["force_stop"].reshape(stop.shape), stop, flat["action"])
        kept = flat.select("action", ("next", "reward"))  # gathered with, summed: as they are
        return flat.exclude("force_stop", "action", ("next", "reward")).apply(compact).update(kept)

    def update(self, trainer, batch: TensorDictBase) -> dict[str, float]:
        """Stores ``batch``, takes the gradient steps it pays for, and sets the exploration
        rate of the next batch from ``trainer.frames``."""
        self.buffer.extend(self._transitions(batch))
        n_steps = max(1, round(self.replay_ratio * batch.numel() / self.batch_size))
        stats: dict[str, float] = {"buffer": float(len(self.buffer)), "loss": float("nan")}
        if len(self.buffer) >= self.learn_starts:
            for minibatch in self._minibatches(n_steps):
                out = self.loss(minibatch)
                trainer.check_finite(out)
                trainer.optim.zero_grad(set_to_none=True)
                out["loss"].backward()
                grad = clip_grad_norm_(trainer.params, trainer.cfg.optim.max_grad_norm)
                trainer.optim.step()
                self.grad_steps += 1
                self.target.step()  # copies at every target_every-th step
            stats.update(loss=float(out["loss"].detach()), grad_norm=float(grad))
        self.egreedy.eps.fill_(self.eps_at(trainer.frames))
        stats.update(eps=float(self.egreedy.eps), grad_steps=float(self.grad_steps))
        return stats

    # ------------------------------------------------------------------ checkpoints
    def state_dict(self) -> dict[str, Any]:
        n = len(self.buffer)
        data = self.buffer[:n] if n else None
        return {
            "grad_steps": self.grad_steps,
            "target": self.target.state_dict(),
            "loss": self.loss.state_dict(),  # the online and the target network
            "buffer": None if data is None else data.to_dict(),
            "cursor": int(self.buffer._writer._cursor) if n else 0,
            "eps": float(self.egreedy.eps),
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.grad_steps = int(state["grad_steps"])
        self.target.load_state_dict(state["target"])
        self.loss.load_state_dict(state["loss"])
        self.buffer = self._make_buffer()
        if state["buffer"] is not None:
            data = TensorDict(state["buffer"])
            data.batch_size = [next(iter(data.values(True, True))).shape[0]]
            self.buffer.extend(data)
            self.buffer._writer._cursor = int(state["cursor"])
        self.egreedy.eps.fill_(float(state["eps"]))
