"""The training loop of the sketch agents (arXiv 1611.01796, Algorithms 1-2).

Reads top to bottom: build the sketch env, the agent, the optimizer, the curriculum and the
collector; then repeat: collect ``frames_per_batch`` transitions, feed the finished episodes to
the curriculum (which sets the task distribution of the next batch), take the gradient steps,
evaluate, log and checkpoint (a training call: :mod:`torchrl_sketch.trainer.calls`).
"""

from __future__ import annotations

import json
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import torch
from tensordict import TensorDictBase

from torchrl_sketch.agents import build_agent
from torchrl_sketch.objectives import SketchActorCriticLoss
from torchrl_sketch.objectives.returns import estimate_with_shared_values
from torchrl_sketch.optim import clip_grad_norm_, init_unit_scaling_, rescale_by_squared_norm_
from torchrl_sketch.trainer import checkpoint as ckpt
from torchrl_sketch.trainer.builders import (
    LinearDecay,
    as_config,
    holdout_tasks,
    make_collector,
    make_curriculum,
    make_optimizer,
    make_sketch_env,
    unread_entries,
)
from torchrl_sketch.trainer.calls import TrainingCalls
from torchrl_sketch.trainer.checks import check_device, check_modes, check_recipe, check_sizes
from torchrl_sketch.trainer.config import ConfigError
from torchrl_sketch.trainer.distributed import DistributedCollector
from torchrl_sketch.trainer.evaluate import (
    evaluate,
    exploration_for,
    final_episodes,
    final_minutes,
)
from torchrl_sketch.trainer.helper import Helper, backward_in_two_threads
from torchrl_sketch.trainer.logging import (
    close_logger,
    log_config,
    log_scalars,
    log_table,
    make_logger,
    plot_learning_curve,
    sketch_lengths,
)
from torchrl_sketch.trainer.overlap import OverlapCollector

__all__ = ["Trainer", "TrainingDiverged"]


class TrainingDiverged(RuntimeError):
    """A loss became NaN or infinite; the last good checkpoint is left in place."""


class Trainer(TrainingCalls):
    """Trains the agent ``cfg.agent.name`` on ``cfg.env``; ``cfg`` is the Hydra config, or any
    mapping of its keys (see :func:`~torchrl_sketch.trainer.config.make_config`).

    Examples:
        >>> trainer = Trainer({"env": {"n_envs": 8}, "collector": {"frames_per_batch": 80,
        ...                    "max_updates": 2}, "eval": {"every": 0}}, run_dir=None)
        >>> summary = trainer.train()
        >>> summary["updates"]
        2
    """

    def __init__(
        self, cfg: Mapping, run_dir: str | Path | None = None, progress: bool = False
    ) -> None:
        self.cfg = cfg = as_config(cfg)
        check_recipe(cfg)
        check_modes(cfg)
        self.device = check_device(cfg.device)
        check_sizes(cfg)
        self.seed = cfg.seed
        torch.manual_seed(self.seed)
        if cfg.threads is not None:  # 1 is the robust choice on a machine shared with others
            torch.set_num_threads(cfg.threads)
        self.run_dir = Path(run_dir) if run_dir is not None else None
        self.progress = progress
        self.frames_per_batch = cfg.collector.frames_per_batch
        self.episodic = cfg.collector.mode == "episodes"
        exploration_for(cfg.eval.mode)  # a bad mode fails here, not at the first evaluation
        self.final_episodes()  # as a bad final evaluation size
        # distributed: the workers step the worlds; this one world gives specs and task names
        local = 1 if cfg.collector.mode == "distributed" else cfg.env.n_envs
        self.env = make_sketch_env(cfg, local, self.seed)
        self.holdout = holdout_tasks(cfg.env, self.env.world.rules.sketches)  # never trained on
        agent = build_agent(cfg, self.env)
        if cfg.agent.get("init", "torch") == "unit_scaling":  # the authors' TF1 initialisation
            for module in (agent.policy, agent.critic):
                if module is not None:
                    init_unit_scaling_(module)
        if self.episodic and not isinstance(agent.loss, SketchActorCriticLoss):
            raise ValueError(
                f"collector.mode=episodes trains the sketch actor-critic loss (paper eq. 2-3); "
                f"agent {cfg.agent.name!r} brings {type(agent.loss).__name__}"
            )
        for module in (agent.policy, agent.critic, agent.loss, agent.actor, agent.eval_actor):
            if module is not None:  # built on the CPU; the learner runs on the env's device
                module.to(self.device)
        self.policy, self.actor, self.critic, self.loss = (
            agent.policy, agent.actor, agent.critic, agent.loss,
        )  # fmt: skip
        self.learner = agent.learner  # None: the on-policy update below
        self.eval_actor = agent.eval_actor if agent.eval_actor is not None else agent.actor
        self.loss.make_value_estimator("mc" if cfg.loss.estimator == "mc" else None)
        self.params = list(self.policy.parameters())
        if self.critic is not None:
            self.params += list(self.critic.parameters())
        self.optim = make_optimizer(cfg.optim, self.params)
        self.lr_at = LinearDecay(cfg.optim.lr, cfg.optim.lr_final, cfg.optim.anneal_frames)
        self.curriculum = make_curriculum(cfg.curriculum, self.env)
        self.env.task_probs = self.curriculum.probs()
        self.updates = self.frames = self.episodes = 0
        self.calls = 0  # train() calls that made this run (a resume continues the count)
        self.elapsed = 0.0
        self.history: list[dict[str, Any]] = []
        self.last_good: Path | None = None
        self._saved_at = -1  # the update of the last checkpoint this run wrote
        self._plotted_at = -float("inf")  # when learning_curve.png was last drawn
        self.logger = make_logger(cfg.logger, self.run_dir)
        log_config(self.logger, cfg)
        self.unread_entries = unread_entries(self.env, agent)  # left out of every batch
        self.collector = make_collector(self.env, self.actor, self.frames_per_batch, cfg,
                                        exclude=self.unread_entries)  # fmt: skip
        if cfg.collector.overlap_values:
            self._values_in_collector()
        # loss.critic_thread: the thread of the critic's half of each minibatch's loss
        self.helper = self._critic_thread() if cfg.loss.critic_thread else None
        self.warm_start_info: dict[str, Any] | None = None
        self._start_from(cfg.checkpoint)

    def _critic_thread(self) -> Helper:
        """``loss.critic_thread``: the helper thread of the critic's half of each loss."""
        if (
            not isinstance(self.loss, SketchActorCriticLoss)
            or self.critic is None
            or (self.learner is not None)
        ):
            raise ConfigError(
                f"loss.critic_thread=true needs the on-policy sketch actor-critic loss with a "
                f"critic (separate actor and critic terms); agent {self.cfg.agent.name!r} "
                f"brings {type(self.loss).__name__}"
            )
        return Helper("sketch-critic")

    def _values_in_collector(self) -> None:
        """``collector.overlap_values``: the collecting thread estimates each batch's values."""
        est = getattr(self.loss, "given_values_estimator", None)
        if est is None or self.critic is None or not isinstance(self.collector, OverlapCollector):
            raise ValueError(
                f"collector.overlap_values=true needs the slice collector's overlap and a loss "
                f"whose estimator takes the critic's values (GAE with a critic); agent "
                f"{self.cfg.agent.name!r} brings {type(self.loss).__name__}"
            )
        key, keys = self.loss.tensor_keys.value, self.loss.tensor_keys
        self.collector.estimate_values(
            self.critic,
            lambda critic, batch: estimate_with_shared_values(est, critic, batch, key),
            [key, ("next", key), keys.advantage, keys.value_target],
        )

    def _start_from(self, c) -> None:
        if c.resume and c.init:
            raise ValueError(
                f"checkpoint.resume={c.resume!r} and checkpoint.init={c.init!r}: give one "
                "(resume continues a run exactly, init starts a new one from another run's weights)"
            )
        if c.init_fresh_stop and not c.init:
            raise ValueError(
                "checkpoint.init_fresh_stop=True needs checkpoint.init (it chooses the warm "
                "start's STOP heads)"
            )
        if c.resume == "auto":  # a sweep's job: continue its own run folder's run, if any
            if self.run_dir is None:
                raise ValueError("checkpoint.resume=auto needs a run folder (run_dir)")
            path = self.run_dir / "checkpoint.pt"
            if path.is_file():
                ckpt.check_same_config(path, self.cfg)
                self.load_checkpoint(path)
        elif c.resume:
            self.load_checkpoint(c.resume)
        if c.init:
            self.warm_start(c.init, fresh_stop=c.init_fresh_stop)

    # ------------------------------------------------------------------ one update
    def lr_now(self) -> float:
        """The learning rate at ``self.frames`` env steps (``optim.lr``, or its linear decay)."""
        return self.lr_at(self.frames)

    def check_finite(self, out: TensorDictBase) -> torch.Tensor:
        """The sum of the ``loss*`` entries of ``out``; raises :class:`TrainingDiverged` if
        it is NaN or infinite."""
        total = sum(v for k, v in out.items() if k.startswith("loss"))
        if not torch.isfinite(total):
            bad = {k: float(v.detach()) for k, v in out.items()}
            raise TrainingDiverged(
                f"non-finite loss at update {self.updates + 1} ({bad}); the last good "
                f"checkpoint is {self.last_good or 'none (no checkpoint written yet)'}"
            )
        return total

    def _update(self, batch: TensorDictBase) -> dict[str, float]:
        lr = self.lr_now()  # from the config, also after a resume (the checkpoint's is old)
        for group in self.optim.param_groups:
            group["lr"] = lr
        if self.learner is not None:
            return {**self.learner.update(self, batch), "lr": lr}
        epochs, minibatches = self.cfg.loss.epochs, self.cfg.loss.minibatches
        with torch.no_grad():  # advantages over (envs, time), once per batch
            if getattr(self.collector, "estimates_values", False):
                pass  # the collecting thread wrote them (collector.overlap_values)
            elif not self._estimate_with_shared_values(batch):
                self.loss.value_estimator(batch)
        keys = self.loss.tensor_keys
        needed = [*self.actor.in_keys, *self.critic.in_keys, keys.action, keys.force_stop,
                  keys.advantage, keys.value_target, keys.sample_log_prob]  # fmt: skip
        # entries beyond the modules' inputs a loss reads (the continuous STOP flag, options)
        needed += list(getattr(self.loss, "minibatch_keys", ()))
        # no "next": smaller minibatches
        flat = batch.select(*dict.fromkeys(needed), strict=False).reshape(-1)
        n = flat.numel()
        for _ in range(epochs):
            order = torch.randperm(n) if minibatches > 1 else torch.arange(n)
            for chunk in order.chunk(minibatches):
                # index_select copies whole rows (``flat[chunk]`` gathers element by element)
                mb = flat.apply(lambda v, c=chunk: v.index_select(0, c), batch_size=[chunk.numel()])
                self.optim.zero_grad(set_to_none=True)
                if self.helper is not None:  # the same gradients, on two cores
                    out = backward_in_two_threads(self.loss, mb, self.helper)
                    self.check_finite(out)
                else:
                    out = self.loss(mb)
                    self.check_finite(out).backward()
                if self.cfg.optim.rescale == "squared_norm":  # the authors' g * min(1, 1/|g|^2)
                    grad_norm = rescale_by_squared_norm_(self.params).sqrt()
                else:
                    grad_norm = clip_grad_norm_(self.params, self.cfg.optim.max_grad_norm)
                self.optim.step()
        norm = getattr(self.policy, "norm", None)  # running observation statistics, if any:
        if norm is not None:  # updated after the epochs, so each batch trains under its own
            norm.update(batch["observation"])
        stats = {k: float(v.detach()) for k, v in out.items()}
        stats["grad_norm"] = float(grad_norm)
        stats["lr"] = self.optim.param_groups[0]["lr"]
        return stats

    def _estimate_with_shared_values(self, batch: TensorDictBase) -> bool:
        """The loss's estimator with one critic call per state
        (:func:`~torchrl_sketch.objectives.returns.estimate_with_shared_values`); False
        (nothing done) where the batch is not ``(worlds, time)`` of running worlds."""
        est = getattr(self.loss, "given_values_estimator", None)
        if est is None or self.critic is None or self.episodic or batch.ndim != 2:
            return False
        estimate_with_shared_values(est, self.critic, batch, self.loss.tensor_keys.value)
        return True

    # ------------------------------------------------------------------ main loop
    def _bounds(self) -> list[tuple[float, float | None]]:
        """(spent, limit) of each of the run's bounds: updates, env steps, episodes, seconds."""
        c = self.cfg.collector
        seconds = None if c.max_minutes is None else 60 * c.max_minutes
        return [(self.updates, c.max_updates), (self.frames, c.max_frames),
                (self.episodes, c.max_episodes), (self.elapsed, seconds)]  # fmt: skip

    def budget_spent(self) -> bool:
        """Whether a stop criterion holds (also: a run resumed at the end of its budget)."""
        return any(lim is not None and cur >= lim for cur, lim in self._bounds())

    def evaluate(self, episodes_per_task: int | None = None, **kwargs) -> torch.Tensor:
        """Per-task completion now, on fresh worlds, without touching the training RNG streams,
        over ``episodes_per_task`` episodes per task (default ``eval.episodes_per_task``);
        ``kwargs`` go to :func:`~torchrl_sketch.trainer.evaluate.evaluate` (``progress``,
        ``deadline``, ``counts``)."""
        e = self.cfg.eval
        per = e.episodes_per_task if episodes_per_task is None else int(episodes_per_task)
        with torch.random.fork_rng():
            torch.manual_seed(self.seed + 1_000_003 * (self.updates + 1))
            env = make_sketch_env(self.cfg, e.n_envs, self.seed + 7919 * (self.updates + 1),
                                  evaluation=True)  # fmt: skip
            return evaluate(env, self.eval_actor, per, mode=e.mode, **kwargs)

    def training_success(self) -> dict[str, Any]:
        """Completion the authors' way: the success rate of the training episodes per task
        over the curriculum's window (or its last period), beside ours on fresh worlds."""
        rate = self.curriculum.r_hat
        return {"train_completion": float(rate.mean()),
                "train_per_task": dict(zip(self.env.task_names, rate.tolist()))}  # fmt: skip

    def final_episodes(self) -> int:
        """Episodes per task of the final evaluation (:func:`final_episodes`)."""
        return final_episodes(self.cfg)

    def final_minutes(self) -> float | None:
        """The final evaluation's time limit (:func:`final_minutes`)."""
        return final_minutes(self.cfg)

    def finish(self) -> dict[str, Any]:
        """Ends the run: releases the collector, then the final evaluation (its own progress
        bar, within :meth:`final_minutes`): appended to the history as the row ``final``,
        plotted, logged, written to the run folder as ``final.json``; then the logger is
        closed. Returns the row."""
        from tqdm.auto import tqdm

        self.shutdown()  # the run's collection is over: its workers, if any, are released
        n_tasks, per = len(self.env.task_names), self.final_episodes()
        limit = self.final_minutes()
        deadline = None if limit is None else time.monotonic() + 60 * limit
        counts = torch.zeros(n_tasks)
        with tqdm(total=n_tasks * per, disable=not self.progress, unit="ep",
                  desc="final evaluation", dynamic_ncols=True) as bar:  # fmt: skip
            per_task = self.evaluate(per, progress=lambda n: bar.update(n - bar.n),
                                     deadline=deadline, counts=counts)  # fmt: skip
        names = list(self.env.task_names)
        row = {
            "final": True, "update": self.updates, "frames": self.frames,
            "episodes": self.episodes, "minutes": self.elapsed / 60,
            "completion": float(per_task.mean()),
            "per_task": dict(zip(names, per_task.tolist())),
            "eval_episodes": dict(zip(names, counts.int().tolist())),
            "complete": bool((counts >= per).all()),
            **self.training_success(),
        }  # fmt: skip
        if not row["complete"]:
            short = {n: c for n, c in row["eval_episodes"].items() if c < per}
            print(f"final evaluation stopped at its {limit:g}-minute limit (eval.final_minutes) "
                  f"short of {per} episodes per task: {short}")  # fmt: skip
        self.history.append(row)
        self.plot()
        log_scalars(self.logger, {"final/completion": row["completion"],
                                  **{f"final/{k}": v for k, v in row["per_task"].items()}},
                    self.frames)  # fmt: skip
        log_table(self.logger, "final/per_task", row["per_task"], row["eval_episodes"])
        if self.run_dir is not None:
            self.run_dir.mkdir(parents=True, exist_ok=True)
            (self.run_dir / "final.json").write_text(json.dumps(row, indent=1))
        close_logger(self.logger)
        self.logger = None
        return row

    def shutdown(self) -> None:
        """Releases the collector's workers (``collector.mode=distributed``: the Ray actors);
        :meth:`finish` calls it. Training cannot continue after it. The single-process
        collectors hold nothing to release (TorchRL's would close the env)."""
        if isinstance(self.collector, (DistributedCollector, OverlapCollector)):
            self.collector.shutdown()
        if self.helper is not None:
            self.helper.close()
            self.helper = None

    def best(self) -> dict[str, Any] | None:
        """The evaluation of highest mean completion so far (the paper reports the Q
        automaton's best iteration), or None before the first."""
        if not self.history:
            return None
        row = max(self.history, key=lambda r: r["completion"])
        return {k: row.get(k) for k in ("update", "frames", "episodes", "completion")}

    def plot(self) -> Path | None:
        """Writes ``learning_curve.png`` (completion per task and mean against episodes)."""
        self._plotted_at = time.monotonic()
        if self.run_dir is None:
            return None
        title = f"{self.cfg.agent.name} agent, {self.cfg.env.name} world"
        return plot_learning_curve(
            self.history, self.env.task_names, self.run_dir / "learning_curve.png", title,
            lengths=sketch_lengths(self.env),
        )  # fmt: skip

    # ------------------------------------------------------------------ checkpoints
    def state_dict(self) -> dict[str, Any]:
        return ckpt.trainer_state(self)

    def save_checkpoint(self, path: str | Path) -> Path:
        """Writes a checkpoint atomically (a temporary file, then a rename)."""
        self.last_good = ckpt.save_checkpoint(self.state_dict(), path)
        self._saved_at = self.updates
        return self.last_good

    def load_checkpoint(self, path: str | Path) -> None:
        """Resumes from ``path``; raises :class:`CheckpointError` if it does not fit."""
        ckpt.load_into(self, path)

    def warm_start(self, path: str | Path, fresh_stop: bool = False) -> dict[str, Any]:
        """Starts this run from another run's weights (see
        :func:`~torchrl_sketch.trainer.checkpoint.warm_start`)."""
        self.warm_start_info = ckpt.warm_start(self, path, fresh_stop)
        return self.warm_start_info
