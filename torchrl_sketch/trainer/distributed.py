"""Collection on Ray workers (``collector.mode=distributed``) through TorchRL's
:class:`~torchrl.collectors.distributed.RayCollector`, for users who outgrow one machine.

Each of ``collector.workers`` workers owns ``env.n_envs / workers`` of the worlds and a copy of
the actor, and collects its share of every batch with
:class:`~torchrl_sketch.trainer.steps.StepCollector`. Before each batch the learner sends its
actor's parameters and the curriculum's task distribution to every worker; the workers' slices
come back stacked as one ``(n_envs, T)`` batch. The learner therefore sees what the
single-process collector gives: on-policy slices of running worlds, under the current task
distribution. A checkpoint stores every worker's worlds and generator, so a resume is exact.

Ray is an optional dependency: ``pip install 'torchrl-sketch[distributed]'``.
"""

from __future__ import annotations

import functools
import math
import os
import sys
import warnings
from collections.abc import Iterable, Iterator
from typing import Any

import torch
from omegaconf import DictConfig, OmegaConf
from tensordict import TensorDictBase
from torchrl.collectors import BaseCollector

from torchrl_sketch.trainer.steps import StepCollector

__all__ = ["DistributedCollector", "SliceWorker", "worker_seed"]

RAY_MISSING = (
    "collector.mode=distributed collects through Ray, which is not installed: "
    "pip install 'torchrl-sketch[distributed]' (or pip install ray)"
)


def worker_seed(seed: int, worker: int) -> int:
    """The seed of worker ``worker``'s worlds and generator in a run of seed ``seed``."""
    return int(seed) + 15_485_863 * (int(worker) + 1)


def worker_config(cfg: DictConfig) -> dict[str, Any]:
    """The run's config as a plain dict for a worker: its worlds and actor run on the CPU
    (a worker needs no accelerator; the batch moves to the learner's device)."""
    plain = OmegaConf.to_container(cfg, resolve=True)
    plain["device"] = "cpu"
    return plain


def make_worker_env(cfg: dict[str, Any], n_envs: int, seed: int):
    """A worker's worlds: ``n_envs`` of the run's sketch env, seeded ``seed``."""
    from torchrl_sketch.trainer.builders import make_sketch_env

    return make_sketch_env(cfg, n_envs, seed)


class SliceWorker(BaseCollector):
    """One worker: its worlds, a copy of the actor and a :class:`StepCollector` over them.

    Built by :class:`~torchrl.collectors.distributed.RayCollector` on a Ray worker (it passes
    TorchRL's collector arguments, of which this class reads ``frames_per_batch``), or in the
    calling process, as the tests do.

    Args:
        create_env_fn: a callable returning the worker's sketch env (or a list of one).
        frames_per_batch: this worker's share of a batch, a multiple of its worlds.
        cfg: the run's config as a plain dict (:func:`worker_config`); builds the actor.
        seed: the seed of this worker's action sampling (its worlds get theirs from
            ``create_env_fn``).
        exclude: entries the learner does not read, left out of the batch.

    Examples:
        >>> from torchrl_sketch.trainer import make_config
        >>> cfg = worker_config(make_config({"env": {"n_envs": 4}}))
        >>> worker = SliceWorker(functools.partial(make_worker_env, cfg, 4, 1), cfg=cfg,
        ...                      seed=1, frames_per_batch=8)
        >>> worker.next().shape
        torch.Size([4, 2])
    """

    def __init__(
        self,
        create_env_fn,
        total_frames: int = -1,
        *,
        frames_per_batch: int,
        cfg: dict[str, Any],
        seed: int,
        exclude: Iterable = (),
        **torchrl_kwargs: Any,  # RayCollector's collector arguments (devices, policy, ...)
    ) -> None:
        super().__init__()
        from torchrl_sketch.agents import build_agent
        from torchrl_sketch.trainer.builders import as_config

        if isinstance(create_env_fn, (list, tuple)):
            if len(create_env_fn) != 1:
                raise ValueError(
                    f"a SliceWorker runs one batched env; got {len(create_env_fn)} env makers"
                )
            (create_env_fn,) = create_env_fn
        config = as_config(cfg)
        if config.threads is not None:
            torch.set_num_threads(config.threads)
        self.env = create_env_fn()
        self.actor = build_agent(config, self.env).actor
        torch.manual_seed(int(seed))  # after the actor's initialisation, which sync replaces
        self.collector = StepCollector(self.env, self.actor, frames_per_batch, exclude=exclude)
        self.frames_per_batch = self.collector.frames_per_batch

    def sync(self, actor_state: dict[str, torch.Tensor], task_probs: torch.Tensor) -> None:
        """Takes the learner's actor parameters and the curriculum's task distribution."""
        self.actor.load_state_dict(actor_state)
        self.env.task_probs = task_probs

    def iterator(self) -> Iterator[TensorDictBase]:
        """Endless batches; each is the collector's reused buffer (Ray copies it on return;
        a caller in this process that keeps one clones it)."""
        while True:
            yield self.collector.next_batch()

    def state_dict(self) -> dict[str, Any]:
        """The worker's worlds and action-sampling generator."""
        return {"env": self.env.runtime_state(), "torch_rng": torch.get_rng_state()}

    def load_state_dict(self, state_dict: dict[str, Any]) -> None:
        torch.set_rng_state(state_dict["torch_rng"])
        self.collector.reset(restore=state_dict["env"])

    def set_seed(self, seed: int, static_seed: bool = False) -> int:
        torch.manual_seed(int(seed))
        return seed

    def shutdown(self, *args, **kwargs) -> None:
        """Nothing to release: the worker's process ends with its Ray actor."""


class DistributedCollector:
    """The trainer's collector over Ray workers (see the module docstring).

    Args:
        env: the learner's sketch env: its ``task_probs`` (set by the curriculum) go to the
            workers before each batch; it is not stepped.
        actor: the learner's actor, whose parameters go to the workers before each batch.
        frames_per_batch: transitions per batch over all workers.
        cfg: the run's config: ``env.n_envs`` worlds split over ``collector.workers``,
            ``collector.worker_cpus`` Ray CPUs each; ``collector.ray_address`` an existing Ray
            cluster (``auto``: the one ``ray start`` made on this node), or None to start Ray
            on this machine.
        exclude: entries the learner does not read (not sent back).
    """

    def __init__(self, env, actor, frames_per_batch: int, cfg: DictConfig, exclude=()) -> None:
        try:
            import ray  # noqa: F401
            from torchrl.collectors.distributed import RayCollector
        except ImportError as err:
            raise ImportError(RAY_MISSING) from err
        c = cfg.collector
        workers, n_envs = int(c.workers), int(cfg.env.n_envs)
        if workers < 1 or n_envs % workers:
            raise ValueError(
                f"collector.workers={c.workers}: expected a positive divisor of "
                f"env.n_envs={n_envs} (each worker steps the same number of worlds)"
            )
        if not c.worker_cpus > 0:
            raise ValueError(f"collector.worker_cpus={c.worker_cpus}: expected a positive number")
        self.env, self.actor = env, actor
        self.workers, self.frames_per_batch = workers, int(frames_per_batch)
        self.device = torch.device(cfg.device)
        plain = worker_config(cfg)
        per = n_envs // workers
        seeds = [worker_seed(cfg.seed, w) for w in range(workers)]
        init = {"address": c.ray_address, "include_dashboard": False, "log_to_driver": True}
        if c.ray_address is None:  # a local Ray: room for every worker, so none waits forever
            init["num_cpus"] = max(os.cpu_count() or 1, math.ceil(workers * c.worker_cpus))
            # Ray starts its workers at nice 15, which starves them beside any busy process
            os.environ.setdefault("RAY_worker_niceness", "0")
        with warnings.catch_warnings():  # the workers build their own actor: no policy here
            warnings.filterwarnings("ignore", message="The policy is not an nn.Module")
            self.ray_collector = RayCollector(
                [functools.partial(make_worker_env, plain, per, s) for s in seeds],
                policy=None,
                frames_per_batch=self.frames_per_batch,
                total_frames=sys.maxsize,  # endless (the trainer stops it); -1 would yield nothing
                collector_class=SliceWorker,
                collector_kwargs=[{"cfg": plain, "seed": s + 1, "exclude": tuple(exclude)}
                                  for s in seeds],
                sync=True,
                ray_init_config=init,
                remote_configs={"num_cpus": float(c.worker_cpus)},
                weight_sync_schemes={},  # sync() sends the weights with the task distribution
            )  # fmt: skip
        self._iter = iter(self.ray_collector)

    def _push(self) -> None:
        import ray

        state = {k: v.detach().cpu() for k, v in self.actor.state_dict().items()}
        probs = torch.as_tensor(self.env.task_probs).detach().cpu()
        ref = ray.put(state)  # one copy in the object store for every worker
        self.ray_collector.map_fn("sync", [(ref, probs)] * self.workers)

    def next_batch(self) -> TensorDictBase:
        """One batch: ``frames_per_batch / n_envs`` steps of every worker's worlds, as one
        ``(n_envs, T)`` TensorDict on the learner's device."""
        self._push()
        with warnings.catch_warnings():  # sync() is the weight synchronisation
            warnings.filterwarnings("ignore", message="RayCollector iteration started before")
            batch = next(self._iter)  # (workers, worlds per worker, T)
        batch = batch.reshape(-1, batch.shape[-1])
        return batch if self.device.type == "cpu" else batch.to(self.device)

    def __iter__(self) -> Iterator[TensorDictBase]:
        while True:
            yield self.next_batch()

    def state_dict(self) -> dict[str, Any]:
        """Every worker's worlds and generator, in worker order."""
        return {"workers": self.ray_collector.map_fn("state_dict")}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        states = state["workers"]
        if len(states) != self.workers:
            raise ValueError(
                f"a checkpoint of {len(states)} workers does not fit collector.workers="
                f"{self.workers}"
            )
        self.ray_collector.map_fn("load_state_dict", [(s,) for s in states])

    def reset(self, **kwargs) -> None:
        """A checkpoint's worlds come through :meth:`load_state_dict`; the learner's env is
        never stepped, so there is nothing to reset here."""

    def shutdown(self) -> None:
        """Stops the workers (and Ray, where this collector started it)."""
        if getattr(self, "ray_collector", None) is not None:
            self.ray_collector.shutdown()
            self.ray_collector = None
