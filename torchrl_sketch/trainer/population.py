"""Several runs stepped as one batch of worlds (a population): whole-episode runs, or runs
that train on slices of the running worlds (:class:`SlicePopulationCollector`).

The faithful recipe collects whole episodes from 100 worlds in lockstep (arXiv 1611.01796, as
the authors' trainer), and a step of 100 worlds costs hardly less than one of 300: the time
goes to per-call overhead, not to the worlds. A population of ``S`` runs (the seeds of one
arm, say) steps ``S x n_envs`` worlds together: block ``s`` (rows ``s*n_envs`` to
``(s+1)*n_envs - 1``) acts with run ``s``'s actor and draws its tasks from run ``s``'s
curriculum, and each run trains on what its own :class:`EpisodeCollector` would have given it,
in distribution: rounds until it holds ``frames_per_batch`` transitions, the first of them,
the rest discarded, its counters as that collector's. A round that a run does not need (it
holds enough, or it has finished) records nothing of its block. The runs share the worlds'
and the sampling's random streams, so a run's random draws depend on its population; each
run keeps its own policy, critic, optimizer, curriculum, evaluations and checkpoints.

Runs that collect slices (``collector.mode=steps``: the option-critic's faithful config) share
the worlds the same way: each step, block ``s`` acts with run ``s``'s actor and its resetting
rows draw their tasks from run ``s``'s curriculum (the env's per-row ``task_probs``); each run
trains on its block's slice: the ``(n_envs, T)`` batch its own
:class:`~torchrl_sketch.trainer.steps.StepCollector` would yield, in distribution (the random
draws are the population's).

:func:`train_population` trains a list of :class:`~torchrl_sketch.trainer.Trainer` this way;
its state file (the shared worlds' and random streams' state) makes a resume exact.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import torch
from tensordict import TensorDictBase
from torchrl.envs.utils import ExplorationType

from torchrl_sketch.trainer.checkpoint import CheckpointError
from torchrl_sketch.trainer.episodes import EpisodeCollector, worlds_of
from torchrl_sketch.trainer.fused import BlockActor, fuse_actors, fuse_option_actors
from torchrl_sketch.trainer.steps import StepCollector

__all__ = [
    "PopulationCollector",
    "PopulationMember",
    "SlicePopulationCollector",
    "SlicePopulationMember",
    "fuse_actors",
    "fuse_option_actors",
    "train_population",
]


def _rows_per_run(env, runs: int, who: str) -> int:
    """The worlds of ``env`` per run (its batch split in ``runs`` equal blocks)."""
    rows = worlds_of(env, who)
    if runs < 1 or rows % runs:
        raise ValueError(
            f"{who}: {rows} worlds for {runs} actors; expected a positive number of actors "
            "dividing the env's batch (n_envs worlds per run)"
        )
    return rows // runs


class SlicePopulationMember:
    """Run ``s``'s stand-in collector in a :class:`SlicePopulationCollector`: its trainer
    counts what each batch holds (``collector.mode=steps``), so there is nothing to count."""

    source = "SlicePopulationCollector.next_batches, one slice"

    def __init__(self, index: int) -> None:
        self.index = index

    def reset(self, **kwargs) -> None:
        """Nothing: the population restores its worlds (:func:`train_population`)."""

    def shutdown(self) -> None:
        """Nothing to release."""

    def __iter__(self):
        raise TypeError(
            f"a population member's batches come from {self.source} of all the runs' worlds "
            "at a time"
        )


class PopulationMember(SlicePopulationMember):
    """Run ``s``'s view of a :class:`PopulationCollector`: after each batch, the counters that
    an :class:`EpisodeCollector` sets (``env_steps``, ``episode_steps``, ``episodes``,
    ``rounds``, ``discarded``, ``episode_ends``), for the run's trainer to read."""

    source = "PopulationCollector.next_batches, one round"

    def __init__(self, index: int) -> None:
        super().__init__(index)
        self.next_traj = 0
        self.episode_ends: TensorDictBase | None = None
        self.clear()

    def clear(self) -> None:
        self.env_steps = self.episode_steps = self.episodes = self.rounds = self.discarded = 0


class PopulationCollector:
    """Whole-episode rounds of ``len(actors)`` runs over one env of ``len(actors) * n_envs``
    worlds (see the module docstring).

    Args:
        env: a batched sketch env, one batch dimension, ``n_envs`` rows per actor.
        actors: each run's actor (block ``s`` of the rows acts with ``actors[s]``).
        frames_per_batch, gamma, max_steps, return_key, exploration_type: as
            :class:`EpisodeCollector`'s, the same for every run; finished worlds are never
            reset within a round (``reset_finished=False``: a block's task draws are its run's).
        seed: seeds the task draws.
        exclude: entries left out of the batches (:class:`EpisodeCollector`'s).
        fuse: act with one forward of all the rows where the actors allow it
            (:class:`~torchrl_sketch.trainer.fused.BlockActor`) instead of one call per run.
    """

    def __init__(self, env, actors: Sequence, frames_per_batch: int, gamma: float = 0.9,
                 max_steps: int | None = None, return_key="value_target",
                 exploration_type=None, seed: int = 0, fuse: bool = True,
                 exclude=()) -> None:  # fmt: skip
        S = len(actors)
        self.env, self.actors, self.n = (
            env,
            list(actors),
            _rows_per_run(env, S, "PopulationCollector"),
        )
        self.act = BlockActor(self.actors, self.n, fuse, env.device)
        self.fused = self.act.fused
        kwargs = {} if exploration_type is None else {"exploration_type": exploration_type}
        self.inner = EpisodeCollector(env, self.act, frames_per_batch, gamma, max_steps,
                                      return_key, reset_finished=False, exclude=exclude,
                                      **kwargs)  # fmt: skip
        self.frames_per_batch = int(frames_per_batch)
        self.members = [PopulationMember(s) for s in range(S)]
        self.rng = torch.Generator().manual_seed(int(seed))
        self.partial = bool(getattr(env, "supports_partial_steps", False))

    def _tasks(self, need: list[int], probs: Sequence[torch.Tensor]) -> torch.Tensor:
        n_tasks = len(self.env.task_names)
        uniform = torch.full((n_tasks,), 1.0 / n_tasks)
        return torch.cat([
            torch.multinomial(torch.as_tensor(probs[s]).detach().float().cpu() if s in need
                              else uniform, self.n, replacement=True, generator=self.rng)
            for s in range(len(self.actors))
        ]).to(self.env.device)  # fmt: skip

    def next_batches(self, active: Sequence[int], probs: Sequence[torch.Tensor]) -> dict:
        """Rounds until every run in ``active`` holds ``frames_per_batch`` transitions.

        Args:
            active: the runs that want a batch (indices into ``actors``).
            probs: every run's task distribution (``probs[s]`` over ``env.task_names``).

        Returns:
            ``{s: batch}`` for ``s`` in ``active``; ``members[s]`` describes the rounds.
        """
        F, n = self.frames_per_batch, self.n
        need = sorted(set(int(s) for s in active))
        pending = {s: [] for s in need}
        ends = {s: [] for s in need}
        have = dict.fromkeys(need, 0)
        for s in need:
            self.members[s].clear()
        while need:
            record = torch.zeros(len(self.actors) * n, dtype=torch.bool)
            for s in need:
                record[s * n : (s + 1) * n] = True
            base = self.inner.next_traj
            kept, summary = self.inner.round(self._tasks(need, probs), record)
            # the kept transitions are in row order: each block's are one slice (a view)
            block = (kept.get(("collector", "traj_ids")).reshape(-1) - base) // n
            cut = torch.searchsorted(block, torch.tensor(need + [len(self.actors)])).tolist()
            for i, s in enumerate(need):
                m = self.members[s]
                mine = kept[cut[i] : cut[i + 1]]
                mine.set(("collector", "traj_ids"), mine.get(("collector", "traj_ids"))
                         - base - s * n + m.next_traj)  # fmt: skip
                e = summary[i * n : (i + 1) * n].clone()
                e.set(("collector", "traj_ids"), e.get(("collector", "traj_ids"))
                      - base - s * n + m.next_traj)  # fmt: skip
                length = e.get("length")
                m.next_traj += n
                m.rounds += 1
                m.episodes += n
                m.episode_steps += int(length.sum())
                # as its own collector counts: its worlds' lockstep steps, or the episodes'
                m.env_steps += int(length.sum()) if self.partial else n * int(length.max())
                pending[s].append(mine)
                ends[s].append(e)
                have[s] += mine.shape[0]
            need = [s for s in need if have[s] < F]
        out = {}
        for s in pending:
            m = self.members[s]
            m.discarded = have[s] - F
            m.episode_ends = torch.cat(ends[s], 0)
            out[s] = torch.cat(pending[s], 0)[:F]
        return out

    def state_dict(self) -> dict[str, Any]:
        return {"env": self.env.runtime_state(), "rng": self.rng.get_state(),
                "torch_rng": torch.get_rng_state(), "inner_next_traj": self.inner.next_traj,
                "next_traj": [m.next_traj for m in self.members]}  # fmt: skip

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.inner.reset(restore=state["env"])
        self.rng.set_state(state["rng"])
        torch.set_rng_state(state["torch_rng"])
        self.inner.next_traj = int(state["inner_next_traj"])
        for m, t in zip(self.members, state["next_traj"]):
            m.next_traj = int(t)


class SlicePopulationCollector:
    """Slices of ``len(actors)`` runs over one env of ``len(actors) * n_envs`` worlds: each
    batch, ``T = frames_per_batch / n_envs`` steps of every world (a
    :class:`~torchrl_sketch.trainer.steps.StepCollector` over all of them); block ``s`` acts
    with ``actors[s]``, and its resetting rows draw their tasks from ``probs[s]`` (the env's
    per-row ``task_probs``). Run ``s``'s batch is its block of the slice, ``(n_envs, T)``.

    Args:
        env: a batched sketch env, one batch dimension, ``n_envs`` rows per actor.
        actors: each run's actor.
        frames_per_batch: each run's transitions per batch (a multiple of ``n_envs``).
        exclude: entries left out of the batches (:class:`StepCollector`'s).
        fuse: act with one forward of all the rows where the actors allow it
            (:class:`~torchrl_sketch.trainer.fused.BlockActor`) instead of one call per run.
        exploration_type: the actors' interaction mode (:class:`StepCollector`'s).
        probs: each run's task distribution for the worlds' first episodes (default: the
            env's own); later ones follow :meth:`next_batches`' ``probs``.
    """

    def __init__(self, env, actors: Sequence, frames_per_batch: int, exclude=(),
                 fuse: bool = True, exploration_type=ExplorationType.RANDOM,
                 probs: Sequence[torch.Tensor] | None = None) -> None:  # fmt: skip
        S = len(actors)
        self.env, self.actors, self.n = (
            env,
            list(actors),
            _rows_per_run(env, S, "SlicePopulationCollector"),
        )
        if int(frames_per_batch) < 1 or int(frames_per_batch) % self.n:
            raise ValueError(
                f"frames_per_batch={frames_per_batch} must be a positive multiple of each run's "
                f"{self.n} worlds"
            )
        self.frames_per_batch = int(frames_per_batch)
        self.members = [SlicePopulationMember(s) for s in range(S)]
        self.act = BlockActor(self.actors, self.n, fuse, env.device)
        self.fused = self.act.fused
        if probs is not None:  # the first episodes' tasks, as each run's own collector's
            self._set_probs(probs)
        self.inner = StepCollector(env, self.act, S * self.frames_per_batch, exclude=exclude,
                                   exploration_type=exploration_type)  # fmt: skip

    def _set_probs(self, probs: Sequence[torch.Tensor]) -> None:
        if len(probs) != len(self.actors):
            raise ValueError(f"{len(probs)} task distributions for {len(self.actors)} runs")
        n = self.n
        self.env.task_probs = torch.cat([
            torch.as_tensor(p).detach().float().to(self.env.device).reshape(1, -1).expand(n, -1)
            for p in probs
        ])  # fmt: skip

    def next_batches(self, active: Sequence[int], probs: Sequence[torch.Tensor]) -> dict:
        """The next slice of every world; returns ``{s: run s's block}`` for ``s`` in
        ``active`` (views of the collector's buffer, overwritten by the next call). The runs
        not in ``active`` (finished) step on with their actors and take nothing."""
        n = self.n
        self._set_probs(probs)
        buf = self.inner.next_batch()
        return {int(s): buf[int(s) * n : (int(s) + 1) * n] for s in active}

    def state_dict(self) -> dict[str, Any]:
        return {"env": self.env.runtime_state(), "torch_rng": torch.get_rng_state()}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.inner.reset(restore=state["env"])
        torch.set_rng_state(state["torch_rng"])


def _check_members(trainers: Sequence):
    """The first run's collector, after checking that every run collects alike: whole
    episodes (``collector.mode=episodes``, ``reset_finished=false``) or slices
    (``collector.mode=steps`` without the overlap), with the same settings and env config."""
    if not trainers:
        raise ValueError("train_population: no trainers")
    first = trainers[0]
    kind = type(first.collector)
    for t in trainers:
        col = t.collector
        episodes = isinstance(col, EpisodeCollector) and not col.reset_finished
        if not (episodes or type(col) is StepCollector) or type(col) is not kind:
            what = type(col).__name__ + (" (reset_finished=True)" if isinstance(
                col, EpisodeCollector) and col.reset_finished else "")  # fmt: skip
            raise ValueError(
                f"train_population: the run of seed {t.seed} collects with {what}; a population "
                "needs every run on collector.mode=episodes with collector.reset_finished=false, "
                "or every run on collector.mode=steps (collector.overlap=false)"
            )
        same = (("frames_per_batch", "gamma", "max_steps", "return_key", "exploration_type")
                if episodes else ("frames_per_batch", "exploration_type"))  # fmt: skip
        diff = [k for k in same if getattr(col, k) != getattr(first.collector, k)]
        if diff or t.cfg.env != first.cfg.env or col.n_envs != first.collector.n_envs:
            raise ValueError(
                f"train_population: the runs of seeds {first.seed} and {t.seed} differ in their "
                f"collection ({diff or 'env'}); a population shares its worlds: the same env "
                "config and collector settings"
            )
    return first.collector


def train_population(trainers: Sequence, state_path: str | Path | None = None,
                     seed: int = 0) -> list[dict[str, Any]]:  # fmt: skip
    """Trains ``trainers`` (runs of one env config and one way of collecting, whole episodes or
    slices; each resumed from its own checkpoint where it has one) as one population; returns
    each one's :meth:`train` summary.

    ``state_path`` holds the shared worlds' and random streams' state, written whenever the
    runs write their checkpoints; a population resumes exactly from it and the runs'
    checkpoints (written at the same updates), and refuses a state file from other updates.
    """
    from torchrl_sketch.trainer.builders import make_sketch_env

    col = _check_members(trainers)
    env = make_sketch_env(trainers[0].cfg, len(trainers) * col.n_envs, seed)
    actors, exclude = [t.actor for t in trainers], trainers[0].unread_entries
    if isinstance(col, StepCollector):
        pop = SlicePopulationCollector(env, actors, col.frames_per_batch, exclude=exclude,
                                       exploration_type=col.exploration_type,
                                       probs=[t.env.task_probs for t in trainers])  # fmt: skip
    else:
        pop = PopulationCollector(env, actors, col.frames_per_batch, col.gamma, col.max_steps,
                                  col.return_key, col.exploration_type, seed,
                                  exclude=exclude)  # fmt: skip
    path = None if state_path is None else Path(state_path)
    if path is not None and path.is_file():
        state = torch.load(path, weights_only=False)
        _step_back(trainers, state["updates"])
        if state["updates"] != [t.updates for t in trainers]:
            raise CheckpointError(
                f"population state {str(path)!r} was written at updates {state['updates']}, "
                f"the runs' checkpoints are at {[t.updates for t in trainers]}: an exact resume "
                "needs both from the same moment"
            )
        pop.load_state_dict(state["population"])
    elif any(t.updates for t in trainers):
        raise CheckpointError(
            f"train_population: runs resumed at updates {[t.updates for t in trainers]} without "
            f"the population's state file ({state_path!r})"
        )
    else:
        torch.manual_seed(seed)  # the sampling stream the runs share
    own = [t.collector for t in trainers]
    runs = [t.begin_training() for t in trainers]
    for t, m in zip(trainers, pop.members):
        t.collector = m
    saved = [t._saved_at for t in trainers]
    summaries: list = [None] * len(trainers)
    try:
        active = []
        for s, t in enumerate(trainers):
            if t.budget_spent():  # ended: its last checkpoint now, as the others go on
                summaries[s] = t.end_training(runs[s])
            else:
                active.append(s)
        while active:
            batches = pop.next_batches(active, [t.env.task_probs for t in trainers])
            still = []
            for s in active:
                t = trainers[s]
                if t.train_step(batches[s], runs[s]) or t.budget_spent():
                    summaries[s] = t.end_training(runs[s])  # its final checkpoint
                else:
                    still.append(s)
            active = still
            if path is not None and [t._saved_at for t in trainers] != saved:
                for t in trainers:  # the state file matches every checkpoint on disk
                    if (
                        t.run_dir is not None
                        and t.cfg.checkpoint.every
                        and t._saved_at != t.updates
                    ):
                        t.save_checkpoint(t.run_dir / "checkpoint.pt")
                _save(path, pop, trainers)
                saved = [t._saved_at for t in trainers]
        if path is not None and [t._saved_at for t in trainers] != saved:
            _save(path, pop, trainers)
    finally:
        for t, c in zip(trainers, own):
            t.collector = c
    return summaries


def _step_back(trainers: Sequence, updates: Sequence[int]) -> None:
    """Resumes from its previous checkpoint each run whose latest one is a save ahead of the
    population's state file: a process stopped between the runs' checkpoints and the state
    file (written right after them) leaves them so, and the previous checkpoints are from the
    state file's moment."""
    import sys

    from torchrl_sketch.trainer.checkpoint import previous_path

    for t, want in zip(trainers, updates):
        if t.updates == want or t.last_good is None:
            continue
        prev = previous_path(t.last_good)
        if not prev.is_file():
            continue
        try:
            at = torch.load(prev, weights_only=True, map_location="cpu")["counters"]["updates"]
        except Exception:  # damaged or not a checkpoint: the mismatch is reported as it is
            continue
        if at == want:
            t.load_checkpoint(prev)
            print(f"population: the run of seed {t.seed} resumes from {str(prev)!r} (update "
                  f"{want}): the population's state file predates its latest checkpoint",
                  file=sys.stderr)  # fmt: skip


def _save(path: Path, pop: PopulationCollector, trainers: Sequence) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(path.suffix + ".tmp")
    state = {"updates": [t.updates for t in trainers], "seeds": [t.seed for t in trainers],
             "population": pop.state_dict()}  # fmt: skip
    torch.save(state, tmp)
    os.replace(tmp, path)
