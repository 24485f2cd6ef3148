"""Whole-episode collection with Monte Carlo returns, as in the authors' trainer (arXiv 1611.01796).

The authors' code (``trainers/curriculum.py``, ``models/modular_ac.py``) runs one episode per
world row in lockstep, each with a task drawn from the task distribution, until every episode
is done or ``max_timesteps`` steps have passed (episodes still running are cut there). Each
episode's transitions get the discounted return-to-go ``running = running * gamma + r``
(backwards, no bootstrap, also not at the cut); transitions whose STOP was forced are dropped;
the rest are appended to an experience list. Rounds repeat until the list holds
``frames_per_batch`` transitions; the update trains on the first ``frames_per_batch`` of them
and the remainder is discarded.

:class:`EpisodeCollector` is that loop over a batched sketch env
(:class:`~torchrl_sketch.SketchEnv`, :class:`~torchrl_sketch.ContinuousSketchEnv`), yielding
flat TensorDicts with the keys TorchRL's ``Collector`` yields plus the return.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence

import torch
from tensordict import TensorDict, TensorDictBase
from tensordict.nn import TensorDictModuleBase
from tensordict.utils import NestedKey
from torchrl.envs import EnvBase
from torchrl.envs.utils import ExplorationType, set_exploration_type

__all__ = ["EpisodeCollector", "discounted_returns"]


def discounted_returns(reward: torch.Tensor, length: torch.Tensor, gamma: float) -> torch.Tensor:
    """Return-to-go of every step of ``B`` episodes laid out on ``[B, T]``, no bootstrap.

    Args:
        reward: float ``(B, T)``: the reward of each step (values past an episode's end are
            ignored).
        length: long ``(B,)``: the number of steps of each episode (``<= T``).
        gamma: the discount.

    Returns:
        float ``(B, T)``: ``sum_{k >= t} gamma^(k - t) r_k`` over the episode's own steps, 0 past
        its end.

    Examples:
        >>> discounted_returns(torch.tensor([[0.0, 0.0, 1.0, 5.0]]), torch.tensor([3]), 0.5)
        tensor([[0.2500, 0.5000, 1.0000, 0.0000]])
    """
    B, T = reward.shape
    inside = torch.arange(T, device=reward.device) < length.reshape(B, 1)
    r = torch.where(inside, reward, torch.zeros((), dtype=reward.dtype, device=reward.device))
    out = torch.empty_like(r)
    running = torch.zeros_like(r[:, 0])
    for t in range(T - 1, -1, -1):  # past an episode's end r is 0, so running stays 0 there
        running = running * gamma + r[:, t]
        out[:, t] = running
    return out


def worlds_of(env: EnvBase, collector: str) -> int:
    """The number of worlds of ``env``, which a ``collector`` needs batched in one dimension."""
    if len(env.batch_size) != 1:
        raise ValueError(
            f"{collector} needs an env with one batch dimension, got batch_size "
            f"{tuple(env.batch_size)}"
        )
    return int(env.batch_size[0])


class EpisodeCollector:
    """Rounds of one whole episode per env row; batches of their first transitions.

    Each round resets every row (each draws its task from ``env.task_probs`` at that moment) and
    steps all rows with ``policy`` (under ``torch.no_grad``) until every row's first episode is
    done or ``max_steps`` steps have passed. Only each row's first episode is recorded. With
    ``reset_finished`` the env resets finished rows itself (``step_and_maybe_reset``); without,
    a finished row is left as it ended: stepped on unreset (its steps are not recorded), or,
    where the env ``supports_partial_steps``, left out of the round's further steps (TorchRL's
    ``"_step"`` mask). The recorded episodes are the same either way, but the resets' random
    draws are missing without them, so the two modes give different, equally valid runs. An
    episode cut by ``max_steps`` keeps its transitions and gets ``("next", "truncated")`` and
    ``("next", "done")`` at its last one. Then, per episode, the discounted return-to-go goes to
    ``return_key`` (the forced STOPs' rewards included), the transitions whose STOP was forced
    (``force_stop``) are dropped and the rest are appended to the pending list: episodes in row
    order, each in time order. Once it holds ``frames_per_batch`` transitions, the first
    ``frames_per_batch`` are yielded as a flat TensorDict and the rest is discarded. (An
    episode whose last step was a forced STOP has no ``done`` row in the batch: count episodes
    with ``episode_ends``.)

    Iteration is endless (the trainer stops it). After each yielded batch, these attributes
    describe the rounds that made it (discarded transitions included):

    - ``env_steps``: world steps taken, ``n_envs`` per lockstep step (rows whose first episode
      ended step on too), or the recorded episodes' steps where the finished rows stand;
    - ``episode_steps``: steps of the recorded episodes (forced STOPs included);
    - ``episodes``, ``rounds``, ``discarded`` (transitions collected but not yielded);
    - ``episode_ends``: one row per episode (all of them, also those whose transitions were
      discarded), for ``CurriculumSampler.update``: ``"task"``, ``"length"``,
      ``("collector", "traj_ids")`` (the ids its transitions carry), and under
      ``"next"``: ``"done"`` (all true), ``"terminated"``, ``"truncated"`` (true where cut),
      ``"reward"`` (the episode's undiscounted total, as the authors' curriculum sums it) and
      ``"success"`` at its last step where the env writes it.

    ``next_traj`` is the id the next recorded episode gets (ids count up from 0, one per
    episode, in row order); a driver that shares the rounds among runs (a population) maps them
    to its runs' own ids, and restores it with its state.

    Args:
        env: a batched sketch env (one batch dimension).
        policy: the actor; it reads the env's observation and writes the action keys (and any
            carried state, which the env handles itself).
        frames_per_batch: transitions per yielded batch (2000 in the authors' code).
        gamma: the discount of the return (0.9 in the authors' code).
        max_steps: the round's step limit (``max_timesteps``, 100 in the authors' code);
            ``None``: the env's own ``max_steps``.
        return_key: where the return goes (the loss's ``value_target``).
        exploration_type: the policy's interaction mode while collecting (sampling, as TorchRL's
            ``Collector`` by default).
        reset_finished: reset the rows whose first episode has ended (see above); ``False``
            saves the resets, about a quarter of a crafting round at 100 worlds.
        exclude: entries left out of the batches, at the root and under ``"next"`` (the
            dense ``observation`` where only its non-zeros are read).

    Examples:
        >>> from torchrl_sketch import SketchEnv
        >>> from torchrl_sketch.envs import CraftEnv
        >>> from torchrl_sketch.modules import SketchPolicy, make_actor
        >>> env = SketchEnv(CraftEnv(batch_size=[4], seed=0), max_steps=10)
        >>> actor = make_actor(SketchPolicy(env.symbols, 1024, env.n_actions))
        >>> collector = EpisodeCollector(env, actor, frames_per_batch=50)
        >>> batch = next(iter(collector))
        >>> batch.shape, bool(batch["force_stop"].any())
        (torch.Size([50]), False)
        >>> collector.episode_ends.shape[0] == collector.episodes == 4 * collector.rounds
        True
    """

    def __init__(
        self,
        env: EnvBase,
        policy: TensorDictModuleBase,
        frames_per_batch: int,
        gamma: float = 0.9,
        max_steps: int | None = None,
        return_key: NestedKey = "value_target",
        exploration_type: ExplorationType = ExplorationType.RANDOM,
        reset_finished: bool = True,
        exclude: Sequence[NestedKey] = (),
    ) -> None:
        n_envs = worlds_of(env, "EpisodeCollector")
        if int(frames_per_batch) < 1:
            raise ValueError(f"frames_per_batch={frames_per_batch}: expected a positive integer")
        max_steps = getattr(env, "max_steps", None) if max_steps is None else max_steps
        if max_steps is None or int(max_steps) < 1:
            raise ValueError(
                f"max_steps={max_steps}: expected a positive step limit (the env has no max_steps)"
            )
        if not 0.0 <= float(gamma) <= 1.0:
            raise ValueError(f"gamma={gamma}: expected a discount in [0, 1]")
        self.env, self.policy = env, policy
        self.frames_per_batch, self.max_steps = int(frames_per_batch), int(max_steps)
        self.gamma, self.return_key = float(gamma), return_key
        self.exploration_type = exploration_type
        self.reset_finished = bool(reset_finished)
        # entries no module reads (the dense observation beside its non-zeros): not stored
        self._drop = [*exclude, *(("next", k) for k in exclude if isinstance(k, str))]
        self.n_envs = n_envs
        self.next_traj = 0
        self._clear_counts()
        self.episode_ends: TensorDictBase | None = None

    def _clear_counts(self) -> None:
        self.env_steps = self.episode_steps = self.episodes = self.rounds = self.discarded = 0

    # ------------------------------------------------------------------ TorchRL collector API
    def reset(self, **kwargs) -> TensorDictBase:
        """Resets the env (e.g. ``reset(restore=env_state)`` to resume); rounds reset anyway."""
        return self.env.reset(**kwargs)

    def shutdown(self) -> None:
        """Nothing to release (single process)."""

    def __iter__(self) -> Iterator[TensorDictBase]:
        while True:
            yield self.next_batch()

    # ------------------------------------------------------------------ collection
    def next_batch(self) -> TensorDictBase:
        """Runs rounds until ``frames_per_batch`` transitions are pending; returns the first
        ``frames_per_batch`` of them and sets the batch's counters (see the class docstring)."""
        self._clear_counts()
        pending, ends, n = [], [], 0
        while n < self.frames_per_batch:
            kept, summary = self.round()
            pending.append(kept)
            ends.append(summary)
            n += kept.shape[0]
        self.discarded = n - self.frames_per_batch
        self.episode_ends = torch.cat(ends, 0)
        return torch.cat(pending, 0)[: self.frames_per_batch]

    @torch.no_grad()
    def round(
        self, tasks: torch.Tensor | None = None, record: torch.Tensor | None = None
    ) -> tuple[TensorDictBase, TensorDictBase]:
        """One lockstep round of ``n_envs`` episodes.

        Args:
            tasks: long ``(n_envs,)``: each row's task (default: drawn from ``env.task_probs``).
            record: bool ``(n_envs,)``: the rows whose episodes the round records (default: all);
                the others are reset with the rest, record nothing and get no summary row
                (they stand where the env takes partial steps; without resets, below).

        Returns:
            ``(transitions, episode_ends)``: the round's kept transitions (flat, with the
            return, no forced STOP) and one summary row per recorded episode (see the class
            docstring).
        """
        env, B = self.env, self.n_envs
        if record is not None and self.reset_finished:
            raise ValueError("round(record=...) leaves rows out: it needs reset_finished=False")
        alive = (torch.ones(B, dtype=torch.bool, device=env.device) if record is None
                 else record.to(env.device, torch.bool).clone())  # first episode still running  # fmt: skip
        recorded = alive.clone()
        length = torch.zeros(B, dtype=torch.long, device=env.device)
        steps = []
        partial = not self.reset_finished and getattr(env, "supports_partial_steps", False)
        with set_exploration_type(self.exploration_type):
            start = None if tasks is None else TensorDict({"task": tasks}, batch_size=[B])
            td = env.reset(start)
            for _ in range(self.max_steps):
                td = self.policy(td)
                if self.reset_finished:
                    out, td = env.step_and_maybe_reset(td)
                else:
                    if partial:
                        td.set("_step", alive.clone())
                    out = env.step(td)
                    out.pop("_step", None)  # the mask is the round's, not a transition's
                    td = env.step_mdp(out)  # the next root, as step_and_maybe_reset makes it
                steps.append(out.exclude(*self._drop) if self._drop else out)
                length += alive
                alive &= ~out.get(("next", "done")).reshape(B)
                if not alive.any():
                    break
        data = torch.stack(steps, 1)  # [B, T], copied out of the per-step outputs
        T = data.shape[1]
        self.rounds += 1
        self.episodes += int(recorded.sum())
        # the row-steps the worlds took: every row every lockstep step, or, where the finished
        # rows stood (partial steps), the recorded episodes' own
        self.env_steps += int(length.sum()) if partial else B * T
        self.episode_steps += int(length.sum())
        rows = torch.arange(B, device=env.device)
        for key in ("truncated", "done"):  # an episode cut by the round's limit ends there
            data.get(("next", key))[rows[alive], T - 1] = True
        reward = data.get(("next", "reward")).reshape(B, T).float()
        returns = discounted_returns(reward, length, self.gamma)
        data.set(self.return_key, returns.unsqueeze(-1))
        data.set(("collector", "traj_ids"), (self.next_traj + rows)[:, None].expand(B, T))
        self.next_traj += B
        inside = torch.arange(T, device=env.device) < length[:, None]
        keep = inside & ~data.get("force_stop").reshape(B, T)
        # data[keep] as one index for every entry (a mask per entry finds its rows each time)
        at = keep.reshape(-1).nonzero().squeeze(1)
        kept = data.reshape(-1).apply(lambda v: v.index_select(0, at), batch_size=[at.numel()])
        ends = self._episode_ends(data, rows, length.clamp_min(1), reward, inside)
        return kept, (ends if bool(recorded.all()) else ends[recorded])

    def _episode_ends(
        self,
        data: TensorDictBase,
        rows: torch.Tensor,
        length: torch.Tensor,
        reward: torch.Tensor,
        inside: torch.Tensor,
    ) -> TensorDictBase:
        wanted = ["task", ("next", "done"), ("next", "terminated"), ("next", "truncated"),
                  ("next", "success"), ("collector", "traj_ids")]  # fmt: skip
        last = data.select(*wanted, strict=False)[rows, length - 1]  # the entries read below
        nxt = {
            "done": torch.ones_like(last.get(("next", "done"))),
            "terminated": last.get(("next", "terminated")),
            "truncated": last.get(("next", "truncated")),
            "reward": (reward * inside).sum(1, keepdim=True),
        }
        success = last.get(("next", "success"), None)
        if success is not None:
            nxt["success"] = success
        ids = {"traj_ids": last.get(("collector", "traj_ids"))}
        return TensorDict(
            {"task": last.get("task"), "length": length.clone(), "collector": ids, "next": nxt},
            batch_size=[rows.numel()],
            device=data.device,
        )
