"""Collection beside learning: the next batch is collected in a second thread while the learner
trains on this one (``collector.overlap=true``).

On two cores the learner and the worlds each keep one busy, instead of taking turns. The worlds'
kernels and torch's ops release the GIL, so two Python threads suffice (no second process, no
copy of the batch between processes). The collecting thread's actor is a copy of the learner's
(:meth:`~torchrl_sketch.modules.policy.CategoricalActor.sampling_copy`), refreshed before each
batch: a batch is collected with the parameters of one update before the batch it follows was
trained on. The losses read the behaviour policy's log-probabilities from the batch, so the
clipped ratio and the advantages stay correct; the policy is one update staler than without
overlap, which the learning result has to show is harmless.

With :meth:`estimate_values` (``collector.overlap_values=true``) the thread also runs the value
estimation of its batch (the critic's values and the advantages, with a copy of the critic
refreshed with the actor's): the values then come from the same parameters as the actions, one
update before the learner's, as in the usual PPO implementations that store the critic's
values during the rollout; the learner no longer computes them.

Runs are reproducible: the copy draws its actions from its own generator, the learner's
minibatch order from torch's global one, and the worlds from theirs; every batch starts from a
fixed point of the learner's sequence. A checkpoint waits for the batch in flight and stores it,
so a resumed run trains on the same batches as one that never stopped.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable, Iterator
from copy import deepcopy
from typing import Any

import torch
from tensordict import TensorDict, TensorDictBase

from torchrl_sketch.modules.policy import CategoricalActor
from torchrl_sketch.trainer.steps import StepCollector

__all__ = ["OverlapCollector"]


class OverlapCollector:
    """A :class:`~torchrl_sketch.trainer.steps.StepCollector` whose next batch is collected in
    a background thread (:meth:`prefetch`) while the caller trains on the current one.

    Args:
        collector: the slice collector (built with ``buffers=2``: the batch being trained on
            stays intact while the next one fills the other buffer). Its policy becomes the
            copy, which always samples, and it no longer sets the interaction mode: that mode
            is process-wide, and the thread would change it under an evaluation in the
            caller's thread.
        actor: the learner's actor (a :class:`CategoricalActor`); the thread samples from a
            copy of it, refreshed at each :meth:`prefetch`.
        seed: seed of the copy's action generator.

    Protocol (the trainer's loop): ``batch = next_batch()``; set what the next batch needs (the
    curriculum's task distribution); :meth:`prefetch`; train on ``batch``. Without a
    :meth:`prefetch`, :meth:`next_batch` collects in the calling thread with the current
    parameters (the first batch, or a caller that never overlaps).

    Examples:
        >>> from torchrl_sketch import SketchEnv
        >>> from torchrl_sketch.envs import CraftEnv
        >>> from torchrl_sketch.modules import SketchPolicy, make_actor
        >>> env = SketchEnv(CraftEnv(batch_size=[4], seed=0))
        >>> actor = make_actor(SketchPolicy(env.symbols, 1024, env.n_actions))
        >>> col = OverlapCollector(StepCollector(env, actor, 20, buffers=2), actor, seed=0)
        >>> first = col.next_batch()
        >>> col.prefetch()  # the second batch fills while the first is trained on
        >>> second = col.next_batch()
        >>> second is not first, second.shape
        (True, torch.Size([4, 5]))
    """

    def __init__(self, collector: StepCollector, actor: CategoricalActor, seed: int) -> None:
        if not isinstance(actor, CategoricalActor):
            raise ValueError(
                f"collector.overlap=true samples from a copy of the actor in another thread, "
                f"which needs a CategoricalActor (the discrete actor-critic agents); got "
                f"{type(actor).__name__}"
            )
        if collector.n_buffers < 2:
            raise ValueError(
                f"OverlapCollector needs a StepCollector with buffers=2 (it has "
                f"{collector.n_buffers}): the batch being trained on would be overwritten"
            )
        self.collector, self.actor = collector, actor
        self.copy = actor.sampling_copy(seed)
        collector.policy = self.copy
        collector.exploration_type = None  # the copy samples whatever the mode
        self._source = [*actor.parameters(), *actor.buffers()]
        self._target = [*self.copy.parameters(), *self.copy.buffers()]
        self.critic_copy: torch.nn.Module | None = None
        self._estimate: Callable[[torch.nn.Module, TensorDictBase], Any] | None = None
        self._estimated_keys: list = []
        self._thread: threading.Thread | None = None
        self._ready: TensorDictBase | None = None  # a batch collected and not yet handed out
        self._error: BaseException | None = None
        # seconds spent collecting (either thread) and waiting for the thread (the caller):
        # which side bounds the pair
        self.collect_s = self.wait_s = 0.0

    @property
    def env(self):
        return self.collector.env

    @property
    def estimates_values(self) -> bool:
        """Whether each batch comes with its values and advantages (:meth:`estimate_values`)."""
        return self._estimate is not None

    def estimate_values(
        self,
        critic: torch.nn.Module,
        estimate: Callable[[torch.nn.Module, TensorDictBase], Any],
        keys: list,
    ) -> None:
        """Runs ``estimate(critic_copy, batch)`` on each batch in the collecting thread, under
        ``no_grad``, with a copy of ``critic`` refreshed with the actor's copy; ``keys`` are the
        entries it writes (kept with a checkpoint's batch collected ahead)."""
        if self._thread is not None or self._ready is not None:
            raise RuntimeError("estimate_values must be set before a batch is collected ahead")
        self.critic_copy = deepcopy(critic).requires_grad_(False)
        self._source += [*critic.parameters(), *critic.buffers()]
        self._target += [*self.critic_copy.parameters(), *self.critic_copy.buffers()]
        self._estimate, self._estimated_keys = estimate, list(keys)

    # ------------------------------------------------------------------ the thread
    def _refresh(self) -> None:
        with torch.no_grad():
            for dst, src in zip(self._target, self._source):
                dst.copy_(src)

    def _collect(self) -> None:
        start = time.perf_counter()
        try:
            batch = self.collector.next_batch()
            if self._estimate is not None:
                with torch.no_grad():  # grad mode is per thread
                    self._estimate(self.critic_copy, batch)
            self._ready = batch
        except BaseException as err:  # handed to the caller at the next wait
            self._error = err
        self.collect_s += time.perf_counter() - start

    def prefetch(self) -> None:
        """Starts collecting the next batch in the background with the actor's parameters as
        they are now (the caller must not step the env until :meth:`next_batch`)."""
        if self._thread is not None or self._ready is not None:
            raise RuntimeError("a batch is already being collected or waiting to be taken")
        self._refresh()
        self._thread = threading.Thread(target=self._collect, name="sketch-collector",
                                        daemon=True)  # fmt: skip
        self._thread.start()

    def wait(self) -> None:
        """Waits for the batch in flight, if any; re-raises what the thread raised."""
        if self._thread is not None:
            start = time.perf_counter()
            self._thread.join()
            self._thread = None
            self.wait_s += time.perf_counter() - start
        if self._error is not None:
            err, self._error = self._error, None
            raise err

    def next_batch(self) -> TensorDictBase:
        """The prefetched batch (waiting for it), or one collected now."""
        self.wait()
        if self._ready is None:
            self._refresh()
            self._collect()
            self.wait()
        batch, self._ready = self._ready, None
        return batch

    def __iter__(self) -> Iterator[TensorDictBase]:
        while True:
            yield self.next_batch()

    # ------------------------------------------------------------------ checkpoints
    def reset(self, **kwargs) -> TensorDictBase:
        """Drops the batch in flight and resets the env (``restore=`` resumes a checkpoint's
        worlds)."""
        self.wait()
        self._ready = None
        return self.collector.reset(**kwargs)

    def state_dict(self) -> dict[str, Any]:
        """The collecting actor's generator and the batch collected ahead, if any (waits for
        it): what a resume needs to train on the same batches."""
        self.wait()
        ready = None
        if self._ready is not None:  # the collector's own entries (and the thread's values)
            keys = [*self.collector.stored_keys(), *self._estimated_keys]
            batch = self._ready.select(*keys, strict=False)
            ready = {"data": batch.to_dict(), "batch_size": list(batch.batch_size)}
        return {"generator": self.copy.generator.get_state(), "ready": ready}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restores :meth:`state_dict` (after :meth:`reset` with the checkpoint's worlds)."""
        self.wait()
        self.copy.generator.set_state(state["generator"])
        ready = state.get("ready")
        self._ready = None
        if ready is not None:
            batch = TensorDict.from_dict(ready["data"], batch_size=ready["batch_size"])
            keys = batch.keys(True)
            # the collector's own entries only: a fresh buffer takes its keys from this batch
            self._ready = self.collector.put_batch(batch.exclude(*self._estimated_keys))
            if all(key in keys for key in self._estimated_keys):
                for key in self._estimated_keys:  # put_batch copies the collector's own only
                    self._ready.set(key, batch.get(key))
            elif self._estimate is not None:  # saved without the thread's values: now's critic
                self._refresh()
                with torch.no_grad():
                    self._estimate(self.critic_copy, self._ready)

    def shutdown(self) -> None:
        """Waits for the thread (nothing else to release)."""
        self.wait()
