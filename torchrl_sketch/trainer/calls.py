"""A training call of :class:`~torchrl_sketch.trainer.loop.Trainer`, in three parts:
:meth:`~TrainingCalls.begin_training` (the progress bar, the clock),
:meth:`~TrainingCalls.train_step` (one update on one batch, its curriculum step, evaluation,
logging and checkpoint) and :meth:`~TrainingCalls.end_training` (the last checkpoint, the
summary). :meth:`~TrainingCalls.train` is the three in a loop over the trainer's collector; a
driver that feeds batches itself (a population, :mod:`torchrl_sketch.trainer.population`)
calls them one by one.
"""

from __future__ import annotations

import time
from typing import Any

from tensordict import TensorDictBase

from torchrl_sketch.trainer.logging import log_scalars
from torchrl_sketch.trainer.overlap import OverlapCollector

__all__ = ["PLOT_EVERY_S", "TrainingCalls"]

# seconds between redraws of learning_curve.png at periodic evaluations (the final one always
# draws it): drawing the per-task panels takes a second or two
PLOT_EVERY_S = 60.0


class TrainingCalls:
    """The training-call methods of the trainer (a mixin: it reads the trainer's ``cfg``,
    counters, collector, curriculum, env, logger and ``_update``)."""

    def _progress(self) -> float | None:
        """The fraction of the run done: the largest over its bounds (None: unbounded)."""
        bounds = self._bounds()
        done = [cur / lim for cur, lim in bounds if lim is not None and lim > 0]
        if any(lim is not None and lim <= 0 for _, lim in bounds):
            return 1.0
        return min(1.0, max(done)) if done else None

    def _evaluate_and_log(self, row: dict[str, Any]) -> float:
        per_task = self.evaluate()
        row["completion"] = completion = float(per_task.mean())
        row["per_task"] = dict(zip(self.env.task_names, per_task.tolist()))
        row.update(self.training_success())
        log_scalars(self.logger, {"eval/completion": completion,
                                  "eval/train_completion": row["train_completion"],
                                  **{f"eval/{k}": v for k, v in row["per_task"].items()}},
                    self.frames)  # fmt: skip
        self.history.append(row)
        if time.monotonic() - self._plotted_at >= PLOT_EVERY_S:  # a plot costs a second or two
            self.plot()
        return completion

    def train(self) -> dict[str, Any]:
        """Trains until a stop criterion (updates, frames, episodes, minutes, target) holds."""
        run = self.begin_training()
        iterator = iter(self.collector)
        while not self.budget_spent():
            if self.train_step(next(iterator), run):
                break
        return self.end_training(run)

    def begin_training(self) -> dict[str, Any]:
        """Starts a call of training (its progress bar and clock): the state that
        :meth:`train_step` and :meth:`end_training` carry. :meth:`train` is the three in a
        loop; a driver that feeds batches itself (a population) calls them."""
        from tqdm.auto import tqdm

        self.calls += 1
        if self.progress and self.run_dir is not None:
            tqdm.write(f"run folder: {self.run_dir}")
        # the bar counts thousandths of the binding bound (updates, env steps, episodes or
        # minutes), so its total and ETA hold for every kind of bound
        bounded = self._progress() is not None
        bar = tqdm(total=1000 if bounded else None, disable=not self.progress,
                   initial=int(1000 * self._progress()) if bounded else self.updates,
                   dynamic_ncols=True, unit="upd" if not bounded else "‰",
                   bar_format=None if not bounded else
                   "{l_bar}{bar}| [{elapsed}<{remaining}{postfix}]")  # fmt: skip
        return {"bar": bar, "bounded": bounded, "completion": float("nan"),
                "start": time.perf_counter() - self.elapsed,
                "overlap": isinstance(self.collector, OverlapCollector)}  # fmt: skip

    def train_step(self, batch: TensorDictBase, run: dict[str, Any]) -> bool:
        """One update on ``batch`` (from ``self.collector``, whose counters describe it), its
        curriculum step, evaluation, logging and checkpoint. Returns ``True`` where the
        target completion is reached."""
        c = self.cfg
        if self.episodic:  # every step the worlds took, every episode of the rounds
            self.frames += self.collector.env_steps
            self.episodes += self.curriculum.update(self.collector.episode_ends)
        else:
            self.frames += batch.numel()
            self.episodes += self.curriculum.update(batch)
        self.curriculum.step()  # the authors' period mode recomputes every N updates
        self.env.task_probs = self.curriculum.probs()  # the next batch's task distribution
        if run["overlap"]:  # the next batch fills in a thread while this one trains
            self.collector.prefetch()
        stats = self._update(batch)
        self.updates += 1
        self.elapsed = time.perf_counter() - run["start"]
        fps = self.frames / max(self.elapsed, 1e-9)
        row = {"update": self.updates, "frames": self.frames, "episodes": self.episodes,
               "minutes": self.elapsed / 60, "l_max": self.curriculum.l_max}  # fmt: skip
        if c.eval.every and self.updates % c.eval.every == 0:
            run["completion"] = self._evaluate_and_log(row)
        log_scalars(self.logger, {**{f"train/{k}": v for k, v in stats.items()},
                                  **self.curriculum.log_dict(),
                                  "train/episodes": self.episodes, "train/fps": fps},
                    self.frames)  # fmt: skip
        bar, bounded = run["bar"], run["bounded"]
        bar.update(int(1000 * self._progress()) - bar.n if bounded else 1)
        bar.set_postfix(upd=self.updates, eps=self.episodes, l_max=self.curriculum.l_max,
                        completion=f"{run['completion']:.2f}", fps=f"{fps:,.0f}")  # fmt: skip
        every = c.checkpoint.every
        if every and self.run_dir is not None and self.updates % every == 0:
            self.save_checkpoint(self.run_dir / "checkpoint.pt")
        target = c.eval.target_completion
        return target is not None and run["completion"] >= target

    def end_training(self, run: dict[str, Any]) -> dict[str, Any]:
        """Ends the call that :meth:`begin_training` started (its last checkpoint); the
        summary that :meth:`train` returns."""
        c = self.cfg
        run["bar"].close()
        if run["overlap"]:  # nothing runs beside the caller once train() returns
            self.collector.wait()
        saved = self.last_good is not None and self._saved_at == self.updates
        if self.run_dir is not None and c.checkpoint.every and not saved:
            self.save_checkpoint(self.run_dir / "checkpoint.pt")
        return {"updates": self.updates, "frames": self.frames, "episodes": self.episodes,
                "minutes": self.elapsed / 60, "completion": run["completion"],
                "fps": self.frames / max(self.elapsed, 1e-9), "history": self.history,
                "best": self.best(), "warm_start": self.warm_start_info,
                "calls": self.calls}  # fmt: skip
